#pragma once
// The Deflection Detector (paper, section 3.1): Preprocessing (a fixed crop around the drilling
// path), Subtraction (residual = current depth - initial depth), Segmentation and Masking (HSV
// thresholds pick the shell; markers and cv::watershed label the inner area, the flap, and the
// outer area, the shell outside the path; drill bit, shadow, groove and invalid depth are in
// neither) and the Detachability classifier (dD = mean inner - mean outer; |dD| > threshold).
//
// How the residual is measured: the initial pair gets SGBM plus sub-pixel refinement once
// (set_baseline). Each current pair is then registered starting from the initial disparity,
// coarse to fine (refine_disparity), so the current disparity is the initial one plus a directly
// measured change, not a second, independently pixel-locked SGBM map; SGBM runs on the current
// pair only if that registration loses too much of the area (a change beyond its reach).

#include "ards/calibration.hpp"
#include "ards/stereo.hpp"

#include <opencv2/core.hpp>

#include <string>
#include <utility>
#include <vector>

namespace ards {

// An OpenCV HSV box (H 0..180, S and V 0..255). h_lo > h_hi wraps around red.
struct HsvRange {
  int h_lo = 0, s_lo = 0, v_lo = 0, h_hi = 180, s_hi = 255, v_hi = 255;
};

struct DetectorParams {
  // Path: where the drilling circle is. from_task: project the circle (centre_task, radius_mm)
  // through the calibration's camera-to-task transform; otherwise centre_px/radius_px in the
  // left rectified image.
  bool path_from_task = true;
  cv::Vec3d path_centre_task{0, 0, 0};
  double path_radius_mm = 4.0;
  cv::Point2d path_centre_px{480, 270};
  double path_radius_px = 130.0;
  // Preprocessing: a square crop centred on the path, half size in mm at the path's depth.
  double crop_half_size_mm = 5.5;
  SgbmParams sgbm;
  RefineParams refine;
  // Current pair: if registration from the baseline keeps less than this fraction of the
  // baseline's valid pixels, SGBM on the current pair restarts it.
  double restart_valid_ratio = 0.7;
  // Segmentation.
  HsvRange shell{8, 60, 110, 30, 255, 255};
  std::vector<HsvRange> exclude;  // removed from the shell mask (drill bit, shadow, groove)
  int erode_px = 5;               // shrink the shell mask so depth windows stay on the shell
  double inner_margin_mm = 0.8;   // inner marker: shell inside radius - margin
  double outer_margin_mm = 0.8;   // outer marker: shell outside radius + margin
  // The outer area's width: shell out to radius + margin + width only, the rim the flap is
  // measured against where the bone around the window bends too (0: out to the crop's edge).
  double outer_width_mm = 0;
  bool check_right_view = true;  // also exclude pixels whose match in the right image is not shell
  // Classifier.
  double threshold_mm = 0.12;
  int min_inner_px = 1500;
  int min_outer_px = 1500;
  double outlier_mm = 1.0;  // residuals further than this from their area's median are dropped (0: keep all)

  void validate() const;  // std::invalid_argument naming the bad field
};

enum DeflectionState : int { kNonDetachable = 0, kDetachable = 1, kInvalid = 2 };

struct DeflectionResult {
  int state = kInvalid;
  double inner_mean_mm = 0, outer_mean_mm = 0, d_mean_mm = 0, threshold_mm = 0;
  int inner_px = 0, outer_px = 0;
  double valid_fraction = 0, processing_ms = 0;
  bool restarted = false;  // SGBM had to restart the registration on this frame
  std::string reason;      // why the state is invalid (empty otherwise)
  // Time per stage (rectify, register, segment, classify), ms, for benchmarks.
  std::vector<std::pair<std::string, double>> stage_ms;
  std::vector<std::pair<std::string, double>> stage_cpu_ms;  // process CPU time (all threads)
  cv::Rect crop;                                             // in the left rectified image
  // On request (with_masks), all crop-sized: residual (CV_32F mm, NaN invalid), inner and outer
  // masks (CV_8U 0/255), watershed labels (CV_32S: 1 inner, 2 outer, -1 boundary).
  cv::Mat residual, inner_mask, outer_mask, labels;
};

class DeflectionDetector {
 public:
  DeflectionDetector(const StereoCalibration& calib, const DetectorParams& params);

  // The initial pair (before drilling): SGBM + refinement, depth, shell mask.
  void set_baseline(const cv::Mat& left, const cv::Mat& right);
  bool has_baseline() const { return !base_disp_.empty(); }
  DeflectionResult process(const cv::Mat& left, const cv::Mat& right, bool with_masks = false) const;

  const Rectification& rectification() const { return rect_; }
  const DetectorParams& params() const { return params_; }
  cv::Rect crop() const { return region_.out; }
  cv::Point2d path_centre_px() const { return centre_px_; }
  double path_radius_px() const { return radius_px_; }
  double px_per_mm() const { return px_per_mm_; }
  cv::Mat baseline_depth() const { return base_depth_.clone(); }  // crop-sized, CV_32F

  // The shell mask (CV_8U 0/255) of a BGR image by the configured HSV ranges.
  cv::Mat shell_mask(const cv::Mat& bgr) const;

 private:
  struct Frame {
    cv::Mat left_colour;  // work-sized rectified BGR
    cv::Mat right_colour;
    cv::Mat left_f, right_f;  // work-sized CV_32F grey
    cv::Mat left_8, right_8;  // work-sized CV_8U grey
  };
  // Rectified work images; `full`: all of them (SGBM), else only what tracking reads.
  void prepare(const cv::Mat& left, const cv::Mat& right, Frame& f, bool full) const;
  std::vector<cv::Point> path_polygon(double radius_mm_or_px_offset) const;

  Rectification rect_;
  DetectorParams params_;
  MatchRegion region_;
  cv::Point2d centre_px_;
  double radius_px_ = 0, px_per_mm_ = 0;
  cv::Mat inner_seed_, outer_seed_;  // crop-sized CV_8U geometric marker regions
  cv::Mat outer_keep_;               // crop-sized CV_8U: where an outer pixel counts (outer_width_mm)
  cv::Rect band_;                    // crop coordinates: the undecided band the watershed floods
  cv::Rect left_roi_, right_roi_;    // work coordinates: what tracking rectifies
  cv::Mat base_disp_, base_depth_, base_shell_;
  int base_valid_ = 0;
};

}  // namespace ards
