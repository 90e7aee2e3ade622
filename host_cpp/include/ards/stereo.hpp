#pragma once
// Disparity and depth on a region of the rectified pair: StereoSGBM on the region plus the margin
// its disparity range needs, then sub-pixel refinement against the images.
//
// Why refinement: at 500 mm one pixel of disparity is ~0.13 mm of depth here, and SGBM's parabola
// interpolation is biased towards whole pixels ("pixel locking"). refine_disparity() runs a dense
// 1-D Lucas-Kanade registration of the right image against the left along the epipolar lines:
// per pixel, Gauss-Newton steps (inverse compositional, the left image's gradient) minimising the
// SSD of L(x) - R(x - d) over a (2r+1)^2 window, every pixel with its own d over its whole
// window (to first order), coarse to fine when the start is far, and warps at full resolution
// with Lanczos-4 (bilinear and bicubic interpolation bias the estimate by the fractional shift,
// up to ~0.04 px). It has no discrete cost curve, so nothing pulls it to whole pixels.

#include "ards/calibration.hpp"

#include <opencv2/core.hpp>

namespace ards {

struct SgbmParams {
  int mode = 2;  // 0 SGBM, 1 HH, 2 3WAY (default), 3 HH4 (cv::StereoSGBM mode values)
  int block_size = 5;
  int num_disparities = 64;        // a multiple of 16
  bool auto_min_disparity = true;  // centre the range on the disparity of the region's reference depth
  int min_disparity = 0;           // used when auto_min_disparity is false
  int p1 = 0;                      // 0: 8 * block_size^2
  int p2 = 0;                      // 0: 32 * block_size^2
  int disp12_max_diff = 1;
  int pre_filter_cap = 31;
  int uniqueness_ratio = 10;
  int speckle_window_size = 100;
  int speckle_range = 2;
  void validate() const;  // std::invalid_argument naming the bad field
};

struct RefineParams {
  bool enabled = true;
  int window_radius = 4;         // window (2r+1)^2 pixels
  int iterations = 2;            // Gauss-Newton steps per pyramid level
  int pyramid_levels = 2;        // coarse to fine when tracking from the baseline (1 = full resolution only)
  bool lanczos = true;           // Lanczos-4 warping at full resolution (linear: faster, biased)
  double max_error_ratio = 0.5;  // window SSD / window variance of the left image above this: invalid
  double min_variance = 1.0;     // grey levels^2 in the window below this: no texture, invalid
  double max_change_px = 8.0;    // refined minus initial disparity beyond this: invalid
  double prefilter_sigma = 0.0;  // Gaussian blur of both images first (px): less interpolation bias
  void validate() const;
};

// Where a disparity computation reads and writes, in rectified pixel coordinates.
struct MatchRegion {
  cv::Rect out;   // disparity is produced here
  cv::Rect work;  // both rectified images are needed here (out + window padding + disparity margin)
  int min_disparity = 0;
  int num_disparities = 0;
  cv::Rect out_in_work() const { return out - work.tl(); }
};

// `out` clipped to the image, the padding for windows and the margin the disparity range needs.
MatchRegion plan_region(const cv::Rect& out, const cv::Size& image, int min_disparity, int num_disparities,
                        int pad);

// SGBM on the rectified grey pair over `region.work` (both CV_8U, work-sized). Returns CV_32F
// disparity over `region.out`, NaN where SGBM found none.
cv::Mat sgbm_disparity(const cv::Mat& left_work, const cv::Mat& right_work, const MatchRegion& region,
                       const SgbmParams& params);

// Refines `init` (CV_32F over region.out, NaN invalid) against the rectified grey pair (CV_32F,
// work-sized). `levels` overrides params.pyramid_levels when > 0. Returns CV_32F over region.out,
// NaN where the start was invalid or the registration is not trustworthy (see RefineParams).
cv::Mat refine_disparity(const cv::Mat& left_work, const cv::Mat& right_work, const MatchRegion& region,
                         const cv::Mat& init, const RefineParams& params, int levels = 0);

// Depth (mm, Z in the left rectified camera) of a disparity map; NaN stays NaN.
cv::Mat disparity_to_depth(const cv::Mat& disparity, const Rectification& rect);

// Full pipeline for one pair: rectify, SGBM, refinement, depth. For `ards depth`.
class DepthEstimator {
 public:
  DepthEstimator(const StereoCalibration& calib, const SgbmParams& sgbm, const RefineParams& refine);
  explicit DepthEstimator(const Rectification& rect, const SgbmParams& sgbm, const RefineParams& refine);

  // Depth over the whole rectified left image (CV_32F, NaN invalid) or only over `roi`.
  cv::Mat depth(const cv::Mat& left, const cv::Mat& right, cv::Rect roi = cv::Rect()) const;
  cv::Mat disparity(const cv::Mat& left, const cv::Mat& right, cv::Rect roi = cv::Rect()) const;
  const Rectification& rectification() const { return rect_; }
  // The SGBM range used for `roi`: centred on the disparity of the task origin unless fixed.
  MatchRegion region_for(const cv::Rect& roi) const;

 private:
  Rectification rect_;
  SgbmParams sgbm_;
  RefineParams refine_;
};

// Grey (CV_8U) and float (CV_32F) versions of an 8-bit BGR or grey image.
void to_grey(const cv::Mat& img, cv::Mat& grey8);

}  // namespace ards
