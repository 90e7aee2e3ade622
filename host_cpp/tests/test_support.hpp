#pragma once
// Synthetic rigs and images for the vision core's C++ tests: a parallel pair looking straight
// down at the task origin, and an analytic texture so sub-pixel shifts have an exact truth.

#include <opencv2/core.hpp>

#include <cmath>
#include <string>

#include "ards/calibration.hpp"

namespace ards::test {

constexpr double kFocal = 16000.0;
constexpr double kBaseline = 2.0;  // parallel cameras: a short baseline keeps the disparity small (64 px)
constexpr double kDistance = 500.0;
constexpr int kWidth = 640;
constexpr int kHeight = 480;

// Parallel cameras, no distortion (rectification is the identity), the left camera above the task
// origin looking down (-z task); `task_offset_x_mm` moves the task frame sideways.
inline StereoCalibration parallel_rig(double task_offset_x_mm = 0.0) {
  StereoCalibration c;
  c.K1 = (cv::Mat_<double>(3, 3) << kFocal, 0, (kWidth - 1) / 2.0, 0, kFocal, (kHeight - 1) / 2.0, 0, 0, 1);
  c.K2 = c.K1.clone();
  c.D1 = cv::Mat::zeros(1, 5, CV_64F);
  c.D2 = cv::Mat::zeros(1, 5, CV_64F);
  c.R = cv::Mat::eye(3, 3, CV_64F);
  c.T = (cv::Mat_<double>(3, 1) << -kBaseline, 0, 0);
  c.image_size = cv::Size(kWidth, kHeight);
  c.T_task_cam = cv::Matx44d(1, 0, 0, task_offset_x_mm, 0, -1, 0, 0, 0, 0, -1, kDistance, 0, 0, 0, 1);
  return c;
}

inline void write_yaml(const StereoCalibration& c, const std::string& path, const char* skip = "") {
  cv::FileStorage fs(path, cv::FileStorage::WRITE);
  auto put = [&](const char* k, const cv::Mat& m) {
    if (std::string(skip) != k) fs << k << m;
  };
  put("K1", c.K1);
  put("D1", c.D1);
  put("K2", c.K2);
  put("D2", c.D2);
  put("R", c.R);
  put("T", c.T);
  if (std::string(skip) != "image_width") fs << "image_width" << c.image_size.width;
  fs << "image_height" << c.image_size.height;
  put("T_task_cam", cv::Mat(c.T_task_cam));
}

// A smooth random-looking texture in 0..255 at continuous coordinates: a sum of sinusoids with
// periods of 7..40 pixels and amplitudes falling with frequency (as lens-blurred speckle does),
// exact at any sub-pixel position.
inline double texture(double x, double y) {
  // {wx, wy, phase, amplitude}
  static const double k[7][4] = {{0.15, 0.06, 0.3, 28}, {-0.12, 0.27, 1.1, 22},  {0.33, -0.21, 2.0, 18},
                                 {0.43, 0.35, 0.7, 13}, {-0.58, -0.31, 2.9, 10}, {0.71, 0.49, 4.1, 7},
                                 {0.86, -0.22, 5.3, 5}};
  double v = 128;
  for (const auto& t : k) v += t[3] * std::sin(t[0] * x + t[1] * y + t[2]);
  return v;
}

// Left and right grey float images of a fronto-parallel textured surface whose disparity at
// left pixel (x, y) is disp(x, y): L(x, y) = tex(x, y), R(x - d, y) = tex(x, y).
template <typename DispFn>
void render_pair(DispFn disp, cv::Mat& left, cv::Mat& right, int width = kWidth, int height = kHeight) {
  left.create(height, width, CV_32F);
  right.create(height, width, CV_32F);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      left.at<float>(y, x) = static_cast<float>(texture(x, y));
      // Right pixel xr sees the surface point the left sees at xr + d (d evaluated there).
      const double d = disp(x, y);
      right.at<float>(y, x) = static_cast<float>(texture(x + d, y));
    }
}

}  // namespace ards::test
