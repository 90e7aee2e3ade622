#pragma once
// Stereo calibration (OpenCV FileStorage YAML) and the rectification derived from it once.

#include <opencv2/core.hpp>

#include <string>

namespace ards {

// What `ards calibrate` writes and the vision core reads. Convention: x2 = R x1 + T (mm);
// T_task_cam maps left-camera coordinates to the task frame (mm, z up).
struct StereoCalibration {
  cv::Mat K1, D1, K2, D2, R, T;  // CV_64F; K 3x3, D 1xN (N in 4, 5, 8, 12, 14), R 3x3, T 3x1
  cv::Size image_size;
  cv::Matx44d T_task_cam = cv::Matx44d::eye();

  // Reads and validates a calibration file; std::invalid_argument names the file and the key.
  static StereoCalibration load(const std::string& path);
  // Checks shapes and values; throws std::invalid_argument saying what is wrong.
  void validate(const std::string& origin = "calibration") const;
  double baseline_mm() const;
};

// Rectification of one calibration, computed once. Rectified images keep the raw image size;
// the left and right principal points differ (no zero-disparity flag), so the disparity of the
// working distance is small and SGBM searches a narrow range.
class Rectification {
 public:
  explicit Rectification(const StereoCalibration& calib);

  const StereoCalibration& calibration() const { return calib_; }
  cv::Size image_size() const { return calib_.image_size; }
  const cv::Mat& R1() const { return R1_; }
  const cv::Mat& R2() const { return R2_; }
  const cv::Mat& P1() const { return P1_; }
  const cv::Mat& P2() const { return P2_; }
  const cv::Mat& Q() const { return Q_; }
  double focal_px() const { return f_; }
  double baseline_mm() const { return baseline_; }
  // cx(left) - cx(right) of the rectified cameras: disparity d = f B / Z + disparity_offset().
  double disparity_offset() const { return dc_; }

  double depth_from_disparity(double d) const { return f_ * baseline_ / (d - dc_); }
  double disparity_from_depth(double z) const { return f_ * baseline_ / z + dc_; }

  // A task-frame point in the left rectified camera (mm) and its rectified pixel.
  cv::Vec3d task_to_rectified(const cv::Vec3d& p_task) const;
  cv::Point2d project_task(const cv::Vec3d& p_task) const;

  // Remaps the raw image into the rectified image's `roi` (only those pixels are computed).
  // Throws std::invalid_argument if the image does not fit the calibration.
  void rectify_left(const cv::Mat& raw, const cv::Rect& roi, cv::Mat& out) const;
  void rectify_right(const cv::Mat& raw, const cv::Rect& roi, cv::Mat& out) const;

  // Throws std::invalid_argument unless `img` is an 8-bit 1- or 3-channel image of the
  // calibration's size; `what` names it in the message.
  void check_image(const cv::Mat& img, const char* what) const;

 private:
  void rectify(const cv::Mat& raw, const cv::Mat& m1, const cv::Mat& m2, const cv::Rect& roi, cv::Mat& out,
               const char* what) const;

  StereoCalibration calib_;
  cv::Mat R1_, R2_, P1_, P2_, Q_;
  cv::Mat map1a_, map1b_, map2a_, map2b_;  // fixed-point maps (CV_16SC2 + CV_16UC1)
  double f_ = 0, baseline_ = 0, dc_ = 0;
  cv::Matx44d T_cam_task_;
};

}  // namespace ards
