#include "ards/stereo.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace ards {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

template <typename V>
[[noreturn]] void bad(const std::string& field, V value, const std::string& why) {
  std::ostringstream msg;
  msg << field << " = " << value << ": " << why;
  throw std::invalid_argument(msg.str());
}

// Median of the finite values of a CV_32F map (0 if none), from every 7th pixel: only used to
// give invalid start pixels a plausible value.
float finite_median(const cv::Mat& m) {
  std::vector<float> v;
  v.reserve(m.total() / 7 + 1);
  for (int y = 0; y < m.rows; ++y) {
    const float* p = m.ptr<float>(y);
    for (int x = (y * 3) % 7; x < m.cols; x += 7)
      if (std::isfinite(p[x])) v.push_back(p[x]);
  }
  if (v.empty()) return 0.0f;
  auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

// Runs fn(y0, y1) over row stripes on OpenCV's thread pool (the detector's 2 cores).
template <typename Fn>
void parallel_rows(int rows, Fn&& fn) {
  const int stripes = std::max(1, std::min(rows / 16, 2 * std::max(cv::getNumThreads(), 1)));
  cv::parallel_for_(cv::Range(0, rows), [&](const cv::Range& r) { fn(r.start, r.end); }, stripes);
}

// Horizontal central difference, (I(x+1) - I(x-1)) / 2, replicated at the borders.
void grad_x(const cv::Mat& src, cv::Mat& dst) {
  cv::Sobel(src, dst, CV_32F, 1, 0, 1, 0.5, 0.0, cv::BORDER_REPLICATE);
}

struct Level {
  cv::Mat L, R;  // CV_32F, work-sized at this level
  cv::Rect out;  // region of the disparity at this level, in this level's work coordinates
};

// Lanczos-4 weights (8 taps) tabulated at 1/1024 px, each row normalised to sum 1. A 1-D
// Lanczos warp has a far smaller phase error than bicubic interpolation, whose fraction-dependent
// bias (up to ~0.035 px on sharp texture) would otherwise reappear as a mild pixel locking.
class LanczosTable {
 public:
  static constexpr int kSteps = 1024;
  LanczosTable() : w_(static_cast<size_t>(kSteps + 1) * 8) {
    for (int s = 0; s <= kSteps; ++s) {
      const double f = static_cast<double>(s) / kSteps;
      double sum = 0;
      double tmp[8];
      for (int k = 0; k < 8; ++k) {
        const double x = (k - 3) - f;  // taps at i-3 .. i+4 for a sample at i + f
        double v = 1.0;
        if (std::abs(x) > 1e-12) {
          const double px = CV_PI * x;
          v = std::abs(x) < 4.0 ? 4.0 * std::sin(px) * std::sin(px / 4.0) / (px * px) : 0.0;
        }
        tmp[k] = v;
        sum += v;
      }
      for (int k = 0; k < 8; ++k)
        w_[static_cast<size_t>(s) * 8 + static_cast<size_t>(k)] = static_cast<float>(tmp[k] / sum);
    }
  }
  const float* weights(float frac) const { return &w_[static_cast<size_t>(std::lround(frac * kSteps)) * 8]; }

 private:
  std::vector<float> w_;
};

const LanczosTable& lanczos() {
  static const LanczosTable table;
  return table;
}

// Rw(y, x) = R(out.y + y, out.x + x - d(y, x)): the right image warped along its rows (the
// epipolar lines), with Lanczos-4 (`fine`) or linear interpolation, clamped at the borders.
void warp_rows(const cv::Mat& R, const cv::Rect& out, const cv::Mat& d, bool fine, cv::Mat& Rw) {
  Rw.create(out.size(), CV_32F);
  const int w = R.cols;
  const LanczosTable& tab = lanczos();
  parallel_rows(out.height, [&](int y_begin, int y_end) {
    for (int y = y_begin; y < y_end; ++y) {
      const float* src = R.ptr<float>(y + out.y);
      const float* dp = d.ptr<float>(y);
      float* o = Rw.ptr<float>(y);
      for (int x = 0; x < out.width; ++x) {
        const float pos = static_cast<float>(x + out.x) - dp[x];
        const float fl = std::floor(pos);
        const int i = static_cast<int>(fl);
        const float f = pos - fl;
        if (fine) {
          const float* k = tab.weights(f);
          float v = 0;
          if (i - 3 >= 0 && i + 4 < w) {
            const float* s0 = src + i - 3;
            for (int t = 0; t < 8; ++t) v += k[t] * s0[t];
          } else {
            for (int t = 0; t < 8; ++t) v += k[t] * src[std::clamp(i - 3 + t, 0, w - 1)];
          }
          o[x] = v;
        } else {
          const int a = std::clamp(i, 0, w - 1), b = std::clamp(i + 1, 0, w - 1);
          o[x] = src[a] + f * (src[b] - src[a]);
        }
      }
    }
  });
}

// Window mean over (2r+1)^2, computed in row stripes in parallel (a ROI's filter reads the rows
// around it from the parent image, so stripes join seamlessly).
void window_mean(const cv::Mat& src, cv::Mat& dst, int radius) {
  const cv::Size k(2 * radius + 1, 2 * radius + 1);
  dst.create(src.size(), CV_MAKETYPE(CV_32F, src.channels()));
  parallel_rows(src.rows, [&](int y0, int y1) {
    cv::Mat out = dst.rowRange(y0, y1);
    cv::boxFilter(src.rowRange(y0, y1), out, CV_32F, k, cv::Point(-1, -1), true, cv::BORDER_REFLECT);
  });
}

// Gauss-Newton on one level, inverse compositional (the gradient is the left image's, so the
// window Hessian sum(Lx^2) is computed once per level), each pixel with its own disparity over
// its whole window. Warping every window by its centre's disparity would cost a warp per pixel;
// instead the residual a neighbour x' computed with its own d(x') is carried to the centre's
// d(x) to first order, e_x(x') = e(x') + Lx(x') (d(x) - d(x')), which makes the step
//     d(x) <- [S(Lx^2 d) - S(Lx e)] / S(Lx^2)        (S: window sum)
// so each step needs one warp of the right image along its rows and one window filter. In the
// linear regime one step lands on the optimum, so all steps warp linearly except the last one at
// full resolution (`final_level`), which warps with Lanczos-4 (params.lanczos) to remove the
// interpolation bias and also yields the quality maps: window SSD / window variance of the left
// image (`ratio`) and that variance (`variance`).
void refine_level(const Level& lv, cv::Mat& d, const RefineParams& p, bool final_level, cv::Mat& ratio,
                  cv::Mat& variance) {
  const cv::Mat Lo = lv.L(lv.out);
  cv::Mat Lx, A;
  grad_x(Lo, Lx);  // a ROI: the border pixels come from the surrounding work image
  const int rows = lv.out.height, cols = lv.out.width;
  const cv::Mat Lx2 = Lx.mul(Lx);
  window_mean(Lx2, A, p.window_radius);
  cv::Mat Rw, acc, sums;
  for (int it = 0; it < p.iterations; ++it) {
    const bool last = final_level && it == p.iterations - 1;
    warp_rows(lv.R, lv.out, d, last && p.lanczos, Rw);  // one step from near the optimum suffices
    const int cn = last ? 3 : 2;
    acc.create(rows, cols, CV_MAKETYPE(CV_32F, cn));
    parallel_rows(rows, [&](int y0, int y1) {
      for (int y = y0; y < y1; ++y) {
        const float* l = Lo.ptr<float>(y);
        const float* lx = Lx.ptr<float>(y);
        const float* lx2 = Lx2.ptr<float>(y);
        const float* r = Rw.ptr<float>(y);
        const float* dp = d.ptr<float>(y);
        float* o = acc.ptr<float>(y);
        for (int x = 0; x < cols; ++x, o += cn) {
          const float e = l[x] - r[x];
          o[0] = lx[x] * e;
          o[1] = lx2[x] * dp[x];
          if (last) o[2] = e * e;
        }
      }
    });
    window_mean(acc, sums, p.window_radius);
    parallel_rows(rows, [&](int y0, int y1) {
      for (int y = y0; y < y1; ++y) {
        const float* s = sums.ptr<float>(y);
        const float* a = A.ptr<float>(y);
        float* dp = d.ptr<float>(y);
        for (int x = 0; x < cols; ++x) {
          const float* sx = s + x * cn;
          if (a[x] <= 1e-6f) continue;
          const float target = (sx[1] - sx[0]) / a[x];
          dp[x] += std::clamp(target - dp[x], -1.0f, 1.0f);
        }
      }
    });
    if (last) {
      // The left image's window variance does not depend on d: computed once, here.
      cv::Mat lm(rows, cols, CV_32FC2), lsum;
      for (int y = 0; y < rows; ++y) {
        const float* l = Lo.ptr<float>(y);
        cv::Vec2f* o = lm.ptr<cv::Vec2f>(y);
        for (int x = 0; x < cols; ++x) o[x] = cv::Vec2f(l[x], l[x] * l[x]);
      }
      window_mean(lm, lsum, p.window_radius);
      ratio.create(rows, cols, CV_32F);
      variance.create(rows, cols, CV_32F);
      for (int y = 0; y < rows; ++y) {
        const float* s = sums.ptr<float>(y);
        const cv::Vec2f* ls = lsum.ptr<cv::Vec2f>(y);
        float* rp = ratio.ptr<float>(y);
        float* vp = variance.ptr<float>(y);
        for (int x = 0; x < cols; ++x) {
          const float var = std::max(ls[x][1] - ls[x][0] * ls[x][0], 0.0f);
          vp[x] = var;
          rp[x] = var > 1e-9f ? s[x * 3 + 2] / var : std::numeric_limits<float>::infinity();
        }
      }
    }
  }
}

}  // namespace

void SgbmParams::validate() const {
  if (mode < 0 || mode > 3) bad("stereo.sgbm.mode", mode, "must be 0 (sgbm), 1 (hh), 2 (3way) or 3 (hh4)");
  if (block_size < 1 || block_size % 2 == 0 || block_size > 21)
    bad("stereo.sgbm.block_size", block_size, "must be odd, 1..21");
  if (num_disparities < 16 || num_disparities % 16 != 0)
    bad("stereo.sgbm.num_disparities", num_disparities, "must be a positive multiple of 16");
  if (p1 < 0) bad("stereo.sgbm.p1", p1, "must be >= 0");
  if (p2 < 0 || (p2 > 0 && p2 <= p1)) bad("stereo.sgbm.p2", p2, "must be 0 (auto) or > p1");
  if (uniqueness_ratio < 0 || uniqueness_ratio > 100)
    bad("stereo.sgbm.uniqueness_ratio", uniqueness_ratio, "must be 0..100");
  if (speckle_window_size < 0) bad("stereo.sgbm.speckle_window_size", speckle_window_size, "must be >= 0");
  if (speckle_range < 0) bad("stereo.sgbm.speckle_range", speckle_range, "must be >= 0");
  if (pre_filter_cap < 1 || pre_filter_cap > 63)
    bad("stereo.sgbm.pre_filter_cap", pre_filter_cap, "must be 1..63");
}

void RefineParams::validate() const {
  if (window_radius < 1 || window_radius > 15)
    bad("stereo.refine.window_radius", window_radius, "must be 1..15");
  if (iterations < 1 || iterations > 50) bad("stereo.refine.iterations", iterations, "must be 1..50");
  if (pyramid_levels < 1 || pyramid_levels > 4)
    bad("stereo.refine.pyramid_levels", pyramid_levels, "must be 1..4");
  if (!(max_error_ratio > 0)) bad("stereo.refine.max_error_ratio", max_error_ratio, "must be > 0");
  if (!(min_variance >= 0)) bad("stereo.refine.min_variance", min_variance, "must be >= 0");
  if (!(max_change_px > 0)) bad("stereo.refine.max_change_px", max_change_px, "must be > 0");
  if (!(prefilter_sigma >= 0 && prefilter_sigma <= 5))
    bad("stereo.refine.prefilter_sigma", prefilter_sigma, "must be 0..5");
}

MatchRegion plan_region(const cv::Rect& out, const cv::Size& image, int min_disparity, int num_disparities,
                        int pad) {
  const cv::Rect img(cv::Point(0, 0), image);
  MatchRegion r;
  r.out = out & img;
  r.min_disparity = min_disparity;
  r.num_disparities = num_disparities;
  if (r.out.area() == 0) return r;
  // Left pixel x matches right pixel x - d, d in [min, min + num): the right image is needed from
  // x - (min + num - 1) to x - min; both images share the work rectangle (SGBM needs that).
  const int left_margin = std::max(0, min_disparity + num_disparities - 1) + pad;
  const int right_margin = std::max(0, -min_disparity) + pad;
  cv::Rect w(r.out.x - left_margin, r.out.y - pad, r.out.width + left_margin + right_margin,
             r.out.height + 2 * pad);
  r.work = w & img;
  return r;
}

void to_grey(const cv::Mat& img, cv::Mat& grey8) {
  if (img.channels() == 3)
    cv::cvtColor(img, grey8, cv::COLOR_BGR2GRAY);
  else
    grey8 = img;
}

cv::Mat sgbm_disparity(const cv::Mat& left_work, const cv::Mat& right_work, const MatchRegion& region,
                       const SgbmParams& p) {
  p.validate();
  if (left_work.size() != region.work.size() || right_work.size() != region.work.size())
    throw std::invalid_argument("sgbm_disparity: images do not match the work region");
  const cv::Rect o = region.out_in_work();
  // SGBM needs the widest disparity to fit inside the region (OpenCV 4.6 also fails badly when
  // it does not): a region squeezed against the image border has no disparity at all.
  const int max_d = region.min_disparity + region.num_disparities;
  if (region.work.width + std::min(region.min_disparity, 0) <= std::max(max_d, 0) + p.block_size)
    return cv::Mat(o.size(), CV_32F, cv::Scalar(kNaN));
  const int cn = left_work.channels();
  const int p1 = p.p1 > 0 ? p.p1 : 8 * cn * p.block_size * p.block_size;
  const int p2 = p.p2 > 0 ? p.p2 : 32 * cn * p.block_size * p.block_size;
  auto sgbm = cv::StereoSGBM::create(region.min_disparity, region.num_disparities, p.block_size, p1, p2,
                                     p.disp12_max_diff, p.pre_filter_cap, p.uniqueness_ratio,
                                     p.speckle_window_size, p.speckle_range, p.mode);
  cv::Mat raw;
  sgbm->compute(left_work, right_work, raw);
  cv::Mat out(o.size(), CV_32F);
  const int invalid = (region.min_disparity - 1) * 16;
  for (int y = 0; y < o.height; ++y) {
    const int16_t* s = raw.ptr<int16_t>(y + o.y) + o.x;
    float* d = out.ptr<float>(y);
    for (int x = 0; x < o.width; ++x) d[x] = s[x] <= invalid ? kNaN : static_cast<float>(s[x]) / 16.0f;
  }
  return out;
}

cv::Mat refine_disparity(const cv::Mat& left_work, const cv::Mat& right_work, const MatchRegion& region,
                         const cv::Mat& init, const RefineParams& p, int levels) {
  p.validate();
  if (left_work.type() != CV_32F || right_work.type() != CV_32F)
    throw std::invalid_argument("refine_disparity: images must be CV_32F grey");
  if (left_work.size() != region.work.size() || right_work.size() != region.work.size())
    throw std::invalid_argument("refine_disparity: images do not match the work region");
  if (init.type() != CV_32F || init.size() != region.out.size())
    throw std::invalid_argument("refine_disparity: the initial disparity does not match the region");
  const int n_levels = levels > 0 ? levels : p.pyramid_levels;

  // Start values: invalid pixels get the median so the whole map can be iterated; they are
  // invalid again at the end.
  const float fill = finite_median(init);
  cv::Mat d0 = init.clone();
  cv::Mat start_valid(init.size(), CV_8U);
  for (int y = 0; y < d0.rows; ++y) {
    float* dp = d0.ptr<float>(y);
    uint8_t* v = start_valid.ptr<uint8_t>(y);
    for (int x = 0; x < d0.cols; ++x) {
      v[x] = std::isfinite(dp[x]) ? 255 : 0;
      if (!v[x]) dp[x] = fill;
    }
  }

  std::vector<Level> pyr(static_cast<size_t>(n_levels));
  if (p.prefilter_sigma > 0) {
    // Interpolating a warped image is only exact for band-limited content: a light blur of both
    // images removes the highest frequencies, whose interpolation error biases the estimate.
    cv::GaussianBlur(left_work, pyr[0].L, cv::Size(), p.prefilter_sigma, 0, cv::BORDER_REPLICATE);
    cv::GaussianBlur(right_work, pyr[0].R, cv::Size(), p.prefilter_sigma, 0, cv::BORDER_REPLICATE);
  } else {
    pyr[0].L = left_work;
    pyr[0].R = right_work;
  }
  pyr[0].out = region.out_in_work();
  for (int k = 1; k < n_levels; ++k) {
    auto& lv = pyr[static_cast<size_t>(k)];
    const auto& up = pyr[static_cast<size_t>(k - 1)];
    cv::pyrDown(up.L, lv.L);
    cv::pyrDown(up.R, lv.R);
    const int x0 = up.out.x / 2, y0 = up.out.y / 2;
    lv.out = cv::Rect(x0, y0, std::max(1, (up.out.x + up.out.width) / 2 - x0),
                      std::max(1, (up.out.y + up.out.height) / 2 - y0)) &
             cv::Rect(0, 0, lv.L.cols, lv.L.rows);
  }

  // Coarse to fine: refine the change from the start at the coarsest level, carry it up.
  cv::Mat change;  // at the current level's out size, in that level's pixels
  for (int k = n_levels - 1; k >= 0; --k) {
    const auto& lv = pyr[static_cast<size_t>(k)];
    const double scale = 1.0 / static_cast<double>(1 << k);
    cv::Mat base;  // the start disparity at this level, in this level's pixels
    if (k == 0) {
      base = d0;
    } else {
      cv::resize(d0, base, lv.out.size(), 0, 0, cv::INTER_AREA);
      base *= scale;
    }
    cv::Mat start = base.clone();
    if (!change.empty()) {
      cv::Mat up;
      cv::resize(change, up, lv.out.size(), 0, 0, cv::INTER_LINEAR);
      start += up * 2.0;
    }
    cv::Mat d = start.clone();
    cv::Mat ratio, variance;
    refine_level(lv, d, p, k == 0, ratio, variance);
    if (k > 0) {
      change = d - base;
    } else {
      const float max_ratio = static_cast<float>(p.max_error_ratio);
      const float min_var = static_cast<float>(p.min_variance);
      const float max_change = static_cast<float>(p.max_change_px);
      for (int y = 0; y < d.rows; ++y) {
        float* dp = d.ptr<float>(y);
        const float* s = d0.ptr<float>(y);
        const float* rp = ratio.ptr<float>(y);
        const float* vp = variance.ptr<float>(y);
        const uint8_t* v = start_valid.ptr<uint8_t>(y);
        for (int x = 0; x < d.cols; ++x) {
          const bool ok = v[x] && rp[x] <= max_ratio && vp[x] >= min_var &&
                          std::abs(dp[x] - s[x]) <= max_change && std::isfinite(dp[x]);
          if (!ok) dp[x] = kNaN;
        }
      }
      return d;
    }
  }
  return cv::Mat();  // not reached
}

cv::Mat disparity_to_depth(const cv::Mat& disparity, const Rectification& rect) {
  CV_Assert(disparity.type() == CV_32F);
  cv::Mat z(disparity.size(), CV_32F);
  const double fb = rect.focal_px() * rect.baseline_mm();
  const double dc = rect.disparity_offset();
  for (int y = 0; y < z.rows; ++y) {
    const float* d = disparity.ptr<float>(y);
    float* o = z.ptr<float>(y);
    for (int x = 0; x < z.cols; ++x) {
      const double den = static_cast<double>(d[x]) - dc;
      o[x] = (std::isfinite(d[x]) && den > 0) ? static_cast<float>(fb / den) : kNaN;
    }
  }
  return z;
}

DepthEstimator::DepthEstimator(const StereoCalibration& calib, const SgbmParams& sgbm,
                               const RefineParams& refine)
    : DepthEstimator(Rectification(calib), sgbm, refine) {}

DepthEstimator::DepthEstimator(const Rectification& rect, const SgbmParams& sgbm, const RefineParams& refine)
    : rect_(rect), sgbm_(sgbm), refine_(refine) {
  sgbm_.validate();
  refine_.validate();
}

MatchRegion DepthEstimator::region_for(const cv::Rect& roi) const {
  int min_d = sgbm_.min_disparity;
  if (sgbm_.auto_min_disparity) {
    const double z = rect_.task_to_rectified(cv::Vec3d(0, 0, 0))[2];
    min_d = static_cast<int>(std::lround(rect_.disparity_from_depth(z))) - sgbm_.num_disparities / 2;
  }
  const int pad = refine_.enabled ? refine_.window_radius + 3 : 0;
  return plan_region(roi, rect_.image_size(), min_d, sgbm_.num_disparities, pad);
}

cv::Mat DepthEstimator::disparity(const cv::Mat& left, const cv::Mat& right, cv::Rect roi) const {
  rect_.check_image(left, "left");
  rect_.check_image(right, "right");
  if (roi.area() == 0) roi = cv::Rect(cv::Point(0, 0), rect_.image_size());
  const MatchRegion region = region_for(roi);
  if (region.out.area() == 0) throw std::invalid_argument("depth: the region lies outside the image");
  cv::Mat l8, r8, lr, rr;
  to_grey(left, l8);
  to_grey(right, r8);
  rect_.rectify_left(l8, region.work, lr);
  rect_.rectify_right(r8, region.work, rr);
  cv::Mat d = sgbm_disparity(lr, rr, region, sgbm_);
  if (!refine_.enabled) return d;
  cv::Mat lf, rf;
  lr.convertTo(lf, CV_32F);
  rr.convertTo(rf, CV_32F);
  return refine_disparity(lf, rf, region, d, refine_, 1);
}

cv::Mat DepthEstimator::depth(const cv::Mat& left, const cv::Mat& right, cv::Rect roi) const {
  if (roi.area() == 0) roi = cv::Rect(cv::Point(0, 0), rect_.image_size());
  const cv::Mat d = disparity(left, right, roi);
  const cv::Mat z_roi = disparity_to_depth(d, rect_);
  const MatchRegion region = region_for(roi);
  if (region.out == roi) return z_roi;
  cv::Mat z(roi.size(), CV_32F, cv::Scalar(kNaN));
  z_roi.copyTo(z(region.out - roi.tl()));
  return z;
}

}  // namespace ards
