#include "ards/deflection.hpp"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace ards {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

template <typename V>
[[noreturn]] void bad(const std::string& field, V value, const std::string& why) {
  std::ostringstream msg;
  msg << field << " = " << value << ": " << why;
  throw std::invalid_argument(msg.str());
}

void check_hsv(const HsvRange& r, const std::string& name) {
  auto in = [&](int v, int hi, const char* f) {
    if (v < 0 || v > hi) bad(name + "." + f, v, "out of range 0.." + std::to_string(hi));
  };
  in(r.h_lo, 180, "h_lo");
  in(r.h_hi, 180, "h_hi");
  in(r.s_lo, 255, "s_lo");
  in(r.s_hi, 255, "s_hi");
  in(r.v_lo, 255, "v_lo");
  in(r.v_hi, 255, "v_hi");
  if (r.s_lo > r.s_hi) bad(name + ".s_lo", r.s_lo, "above s_hi");
  if (r.v_lo > r.v_hi) bad(name + ".v_lo", r.v_lo, "above v_hi");
}

// HSV box test; a hue range with h_lo > h_hi wraps around 180.
void in_hsv(const cv::Mat& hsv, const HsvRange& r, cv::Mat& out) {
  if (r.h_lo <= r.h_hi) {
    cv::inRange(hsv, cv::Scalar(r.h_lo, r.s_lo, r.v_lo), cv::Scalar(r.h_hi, r.s_hi, r.v_hi), out);
    return;
  }
  cv::Mat a, b;
  cv::inRange(hsv, cv::Scalar(r.h_lo, r.s_lo, r.v_lo), cv::Scalar(180, r.s_hi, r.v_hi), a);
  cv::inRange(hsv, cv::Scalar(0, r.s_lo, r.v_lo), cv::Scalar(r.h_hi, r.s_hi, r.v_hi), b);
  cv::bitwise_or(a, b, out);
}

// Mean of `values` after dropping those further than `outlier` from their median (0: none).
double robust_mean(std::vector<float>& values, double outlier, int& used) {
  used = 0;
  if (values.empty()) return 0.0;
  double centre = 0.0;
  if (outlier > 0) {
    auto mid = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
    std::nth_element(values.begin(), mid, values.end());
    centre = *mid;
  }
  double sum = 0.0;
  for (float v : values) {
    if (outlier > 0 && std::abs(v - centre) > outlier) continue;
    sum += v;
    ++used;
  }
  return used > 0 ? sum / used : 0.0;
}

// CPU time of the whole process (all threads), ms: what a stage costs when the machine is busy.
double process_cpu_ms() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) * 1e-6;
}

}  // namespace

void DetectorParams::validate() const {
  sgbm.validate();
  refine.validate();
  if (!(path_radius_mm > 0)) bad("path.radius_mm", path_radius_mm, "must be > 0");
  if (!path_from_task && !(path_radius_px > 0)) bad("path.radius_px", path_radius_px, "must be > 0");
  if (!(crop_half_size_mm > path_radius_mm + outer_margin_mm))
    bad("crop.half_size_mm", crop_half_size_mm, "must exceed path radius + outer margin");
  if (!(restart_valid_ratio >= 0 && restart_valid_ratio <= 1))
    bad("stereo.restart_valid_ratio", restart_valid_ratio, "must be 0..1");
  check_hsv(shell, "segmentation.shell");
  for (size_t i = 0; i < exclude.size(); ++i)
    check_hsv(exclude[i], "segmentation.exclude[" + std::to_string(i) + "]");
  if (erode_px < 0 || erode_px > 50) bad("segmentation.erode_px", erode_px, "must be 0..50");
  if (!(inner_margin_mm >= 0 && inner_margin_mm < path_radius_mm))
    bad("segmentation.inner_margin_mm", inner_margin_mm, "must be 0..radius");
  if (!(outer_margin_mm >= 0)) bad("segmentation.outer_margin_mm", outer_margin_mm, "must be >= 0");
  if (!(outer_width_mm >= 0)) bad("segmentation.outer_width_mm", outer_width_mm, "must be >= 0");
  if (!(threshold_mm > 0)) bad("classifier.threshold_mm", threshold_mm, "must be > 0");
  if (min_inner_px < 1) bad("classifier.min_inner_px", min_inner_px, "must be >= 1");
  if (min_outer_px < 1) bad("classifier.min_outer_px", min_outer_px, "must be >= 1");
  if (!(outlier_mm >= 0)) bad("classifier.outlier_mm", outlier_mm, "must be >= 0");
}

DeflectionDetector::DeflectionDetector(const StereoCalibration& calib, const DetectorParams& params)
    : rect_(calib), params_(params) {
  params_.validate();
  const double z_path = rect_.task_to_rectified(params_.path_centre_task)[2];
  if (!(z_path > 0)) throw std::invalid_argument("path.centre_task_mm lies behind the left camera");
  px_per_mm_ = rect_.focal_px() / z_path;
  if (params_.path_from_task) {
    centre_px_ = rect_.project_task(params_.path_centre_task);
    radius_px_ = 0;
    for (const auto& p : path_polygon(0.0)) radius_px_ += cv::norm(cv::Point2d(p) - centre_px_);
    radius_px_ /= static_cast<double>(path_polygon(0.0).size());
  } else {
    centre_px_ = params_.path_centre_px;
    radius_px_ = params_.path_radius_px;
  }
  const int half = static_cast<int>(std::lround(params_.crop_half_size_mm * px_per_mm_));
  const cv::Rect crop(static_cast<int>(std::lround(centre_px_.x)) - half,
                      static_cast<int>(std::lround(centre_px_.y)) - half, 2 * half, 2 * half);
  int min_d = params_.sgbm.min_disparity;
  if (params_.sgbm.auto_min_disparity)
    min_d =
        static_cast<int>(std::lround(rect_.disparity_from_depth(z_path))) - params_.sgbm.num_disparities / 2;
  const int levels = std::max(params_.refine.pyramid_levels, 1);
  const int pad = (params_.refine.window_radius + 3) << (levels - 1);
  region_ = plan_region(crop, rect_.image_size(), min_d, params_.sgbm.num_disparities, pad);
  if (region_.out.area() == 0) return;  // the path is out of view: every frame is invalid

  // Marker regions from the path geometry: shell well inside the path is flap, well outside it
  // is body; the watershed decides the band in between (the groove and its edges).
  const cv::Point tl = region_.out.tl();
  auto shifted = [&](std::vector<cv::Point> poly) {
    for (auto& p : poly) p -= tl;
    return poly;
  };
  inner_seed_ = cv::Mat::zeros(region_.out.size(), CV_8U);
  outer_seed_ = cv::Mat(region_.out.size(), CV_8U, cv::Scalar(255));
  const auto inner_poly = shifted(path_polygon(-params_.inner_margin_mm));
  const auto outer_poly = shifted(path_polygon(params_.outer_margin_mm));
  cv::fillPoly(inner_seed_, std::vector<std::vector<cv::Point>>{inner_poly}, cv::Scalar(255));
  cv::fillPoly(outer_seed_, std::vector<std::vector<cv::Point>>{outer_poly}, cv::Scalar(0));
  outer_keep_ = cv::Mat(region_.out.size(), CV_8U, cv::Scalar(255));
  if (params_.outer_width_mm > 0) {
    outer_keep_.setTo(0);
    const auto rim_poly = shifted(path_polygon(params_.outer_margin_mm + params_.outer_width_mm));
    cv::fillPoly(outer_keep_, std::vector<std::vector<cv::Point>>{rim_poly}, cv::Scalar(255));
    outer_seed_ &= outer_keep_;
  }
  band_ = (cv::boundingRect(outer_poly) + cv::Size(6, 6) - cv::Point(3, 3)) &
          cv::Rect(cv::Point(0, 0), region_.out.size());

  // The parts of the work images tracking reads: the crop plus the window padding on the left,
  // and on the right what the crop's disparity range reaches.
  const cv::Rect o = region_.out_in_work();
  const cv::Rect all(cv::Point(0, 0), region_.work.size());
  left_roi_ = cv::Rect(o.x - pad, o.y - pad, o.width + 2 * pad, o.height + 2 * pad) & all;
  const int max_d = region_.min_disparity + region_.num_disparities - 1;
  right_roi_ = cv::Rect(o.x - max_d - pad, o.y - pad, o.width + (max_d - region_.min_disparity) + 2 * pad,
                        o.height + 2 * pad) &
               all;
}

std::vector<cv::Point> DeflectionDetector::path_polygon(double offset_mm) const {
  constexpr int kPoints = 96;
  std::vector<cv::Point> poly;
  poly.reserve(kPoints);
  for (int i = 0; i < kPoints; ++i) {
    const double a = 2.0 * CV_PI * i / kPoints;
    cv::Point2d p;
    if (params_.path_from_task) {
      const double r = params_.path_radius_mm + offset_mm;
      const cv::Vec3d c = params_.path_centre_task;
      p = rect_.project_task(cv::Vec3d(c[0] + r * std::cos(a), c[1] + r * std::sin(a), c[2]));
    } else {
      const double r = params_.path_radius_px + offset_mm * px_per_mm_;
      p = params_.path_centre_px + cv::Point2d(r * std::cos(a), r * std::sin(a));
    }
    poly.emplace_back(static_cast<int>(std::lround(p.x)), static_cast<int>(std::lround(p.y)));
  }
  return poly;
}

cv::Mat DeflectionDetector::shell_mask(const cv::Mat& bgr) const {
  cv::Mat hsv, mask, ex;
  cv::cvtColor(bgr, hsv, cv::COLOR_BGR2HSV);
  in_hsv(hsv, params_.shell, mask);
  for (const auto& r : params_.exclude) {
    in_hsv(hsv, r, ex);
    mask.setTo(0, ex);
  }
  return mask;
}

void DeflectionDetector::prepare(const cv::Mat& left, const cv::Mat& right, Frame& f, bool full) const {
  rect_.check_image(left, "left");
  rect_.check_image(right, "right");
  if (left.channels() != 3 || right.channels() != 3)
    throw std::invalid_argument("the detector needs BGR images (HxWx3) for segmentation");
  const cv::Rect work = region_.work;
  if (full) {
    rect_.rectify_left(left, work, f.left_colour);
    rect_.rectify_right(right, work, f.right_colour);
    cv::cvtColor(f.left_colour, f.left_8, cv::COLOR_BGR2GRAY);
    cv::cvtColor(f.right_colour, f.right_8, cv::COLOR_BGR2GRAY);
    f.left_8.convertTo(f.left_f, CV_32F);
    f.right_8.convertTo(f.right_f, CV_32F);
    return;
  }
  // Tracking needs the left image only around the crop and the right one only where the crop's
  // disparity range can reach: rectify just those parts of the work images.
  auto part = [&](const cv::Mat& raw, const cv::Rect& roi, bool is_left, cv::Mat& colour, cv::Mat& grey) {
    colour.create(work.size(), CV_8UC3);
    grey.create(work.size(), CV_32F);
    grey.setTo(0);
    cv::Mat c = colour(roi), g8, g = grey(roi);
    if (is_left)
      rect_.rectify_left(raw, roi + work.tl(), c);
    else
      rect_.rectify_right(raw, roi + work.tl(), c);
    cv::cvtColor(c, g8, cv::COLOR_BGR2GRAY);
    g8.convertTo(g, CV_32F);
  };
  part(left, left_roi_, true, f.left_colour, f.left_f);
  part(right, right_roi_, false, f.right_colour, f.right_f);
  f.left_8.release();
  f.right_8.release();
}

void DeflectionDetector::set_baseline(const cv::Mat& left, const cv::Mat& right) {
  rect_.check_image(left, "left");
  rect_.check_image(right, "right");
  if (region_.out.area() == 0) {
    base_disp_ = cv::Mat();
    return;
  }
  Frame f;
  prepare(left, right, f, true);
  const cv::Mat init = sgbm_disparity(f.left_8, f.right_8, region_, params_.sgbm);
  base_disp_ =
      params_.refine.enabled ? refine_disparity(f.left_f, f.right_f, region_, init, params_.refine, 1) : init;
  base_depth_ = disparity_to_depth(base_disp_, rect_);
  base_shell_ = shell_mask(f.left_colour(region_.out_in_work()));
  base_valid_ = 0;
  for (int y = 0; y < base_disp_.rows; ++y) {
    const float* d = base_disp_.ptr<float>(y);
    for (int x = 0; x < base_disp_.cols; ++x) base_valid_ += std::isfinite(d[x]) ? 1 : 0;
  }
}

DeflectionResult DeflectionDetector::process(const cv::Mat& left, const cv::Mat& right,
                                             bool with_masks) const {
  const auto t0 = std::chrono::steady_clock::now();
  DeflectionResult res;
  res.threshold_mm = params_.threshold_mm;
  res.crop = region_.out;
  auto t_stage = t0;
  double cpu_stage = process_cpu_ms();
  auto stage = [&](const char* name) {
    const auto now = std::chrono::steady_clock::now();
    const double cpu = process_cpu_ms();
    res.stage_ms.emplace_back(name, std::chrono::duration<double, std::milli>(now - t_stage).count());
    res.stage_cpu_ms.emplace_back(name, cpu - cpu_stage);
    t_stage = now;
    cpu_stage = cpu;
  };
  auto finish = [&](DeflectionResult& r) -> DeflectionResult& {
    r.processing_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return r;
  };
  rect_.check_image(left, "left");
  rect_.check_image(right, "right");
  if (region_.out.area() == 0) {
    res.reason = "the drilling path is out of the camera's view";
    return finish(res);
  }
  if (!has_baseline()) throw std::logic_error("no baseline: call set_baseline with the initial pair first");

  // Subtraction: register the current pair from the initial disparity (see the header).
  Frame f;
  // Near the image border the right image may hold none of the crop's disparity range: then
  // rectify the work images whole, as SGBM needs them.
  const bool whole = !params_.refine.enabled || left_roi_.empty() || right_roi_.empty();
  prepare(left, right, f, whole);
  stage("rectify");
  cv::Mat disp = params_.refine.enabled
                     ? refine_disparity(f.left_f, f.right_f, region_, base_disp_, params_.refine)
                     : sgbm_disparity(f.left_8, f.right_8, region_, params_.sgbm);
  int valid = cv::countNonZero(disp == disp);  // NaN != NaN
  if (params_.refine.enabled && valid < params_.restart_valid_ratio * base_valid_) {
    prepare(left, right, f, true);  // SGBM needs both work images whole
    const cv::Mat init = sgbm_disparity(f.left_8, f.right_8, region_, params_.sgbm);
    disp = refine_disparity(f.left_f, f.right_f, region_, init, params_.refine, 1);
    valid = cv::countNonZero(disp == disp);
    res.restarted = true;
  }
  cv::Mat residual = disparity_to_depth(disp, rect_) - base_depth_;  // NaN propagates
  const cv::Rect o = region_.out_in_work();
  const cv::Mat colour = f.left_colour(o);
  stage("register");

  // Segmentation and masking.
  cv::Mat shell = shell_mask(colour);
  // The watershed floods the colour image with everything that is not shell painted black, so
  // the flap and body fronts meet inside the groove rather than at some texture edge.
  cv::Mat flood_image;
  colour.copyTo(flood_image);
  flood_image.setTo(cv::Scalar::all(0), shell == 0);
  cv::bitwise_and(shell, base_shell_, shell);
  if (params_.check_right_view && right_roi_.empty()) {
    shell.setTo(0);  // the right image sees none of the crop: no pixel's match can be shell
  } else if (params_.check_right_view) {
    // A left pixel whose match in the right image is drill, shadow or groove is not shell there.
    const cv::Rect rr = right_roi_;
    const cv::Mat right_shell = shell_mask(f.right_colour(rr));
    for (int y = 0; y < shell.rows; ++y) {
      const float* d = disp.ptr<float>(y);
      uint8_t* s = shell.ptr<uint8_t>(y);
      const int yr = y + o.y - rr.y;
      const uint8_t* rs = (yr >= 0 && yr < rr.height) ? right_shell.ptr<uint8_t>(yr) : nullptr;
      for (int x = 0; x < shell.cols; ++x) {
        if (!s[x] || !std::isfinite(d[x])) continue;
        const int xr = static_cast<int>(std::floor(static_cast<float>(x + o.x - rr.x) - d[x] + 0.5f));
        if (!rs || xr < 0 || xr >= rr.width || !rs[xr]) s[x] = 0;
      }
    }
  }
  if (params_.erode_px > 0) {
    const int k = 2 * params_.erode_px + 1;
    // A square like the depth window: a kept pixel's whole window lies on shell.
    cv::erode(shell, shell, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(k, k)));
  }
  cv::Mat markers(shell.size(), CV_32S, cv::Scalar(0));
  markers.setTo(1, inner_seed_ & shell);
  markers.setTo(2, outer_seed_ & shell);
  const int inner_seeds = cv::countNonZero(markers == 1);
  const int outer_seeds = cv::countNonZero(markers == 2);

  // valid_fraction counts crop pixels with a residual.
  int finite = 0;
  for (int y = 0; y < residual.rows; ++y) {
    const float* r = residual.ptr<float>(y);
    for (int x = 0; x < residual.cols; ++x) finite += std::isfinite(r[x]) ? 1 : 0;
  }
  res.valid_fraction = static_cast<double>(finite) / static_cast<double>(residual.total());

  cv::Mat inner_mask(shell.size(), CV_8U, cv::Scalar(0)), outer_mask(shell.size(), CV_8U, cv::Scalar(0));
  std::vector<float> inner_v, outer_v;
  stage("segment");
  if (inner_seeds > 0 && outer_seeds > 0) {
    // Only the band between the two marker regions is undecided: flood just its bounding box, at
    // half resolution (the boundary it finds lies in the groove, which is excluded anyway), then
    // put back the seeds, which the box border or the scaling may have relabelled.
    cv::Mat small_image, small_markers, labels;
    cv::resize(flood_image(band_), small_image, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
    cv::resize(markers(band_), small_markers, small_image.size(), 0, 0, cv::INTER_NEAREST);
    cv::watershed(small_image, small_markers);
    cv::resize(small_markers, labels, band_.size(), 0, 0, cv::INTER_NEAREST);
    labels.copyTo(markers(band_));
    markers.setTo(1, inner_seed_ & shell);
    markers.setTo(2, outer_seed_ & shell);
    stage("watershed");
    inner_v.reserve(static_cast<size_t>(inner_seeds) * 2);
    outer_v.reserve(static_cast<size_t>(outer_seeds) * 2);
    for (int y = 0; y < markers.rows; ++y) {
      const int* m = markers.ptr<int>(y);
      const uint8_t* s = shell.ptr<uint8_t>(y);
      const float* r = residual.ptr<float>(y);
      uint8_t* im = inner_mask.ptr<uint8_t>(y);
      uint8_t* om = outer_mask.ptr<uint8_t>(y);
      const uint8_t* keep = outer_keep_.ptr<uint8_t>(y);
      for (int x = 0; x < markers.cols; ++x) {
        if (!s[x] || !std::isfinite(r[x])) continue;
        if (m[x] == 1) {
          inner_v.push_back(r[x]);
          im[x] = 255;
        } else if (m[x] == 2 && keep[x]) {
          outer_v.push_back(r[x]);
          om[x] = 255;
        }
      }
    }
  }
  // Detachability classifier.
  res.inner_mean_mm = robust_mean(inner_v, params_.outlier_mm, res.inner_px);
  res.outer_mean_mm = robust_mean(outer_v, params_.outlier_mm, res.outer_px);
  res.d_mean_mm = res.inner_mean_mm - res.outer_mean_mm;
  if (res.inner_px < params_.min_inner_px) {
    res.state = kInvalid;
    res.reason = "too few valid flap pixels (" + std::to_string(res.inner_px) + " < " +
                 std::to_string(params_.min_inner_px) + ")";
  } else if (res.outer_px < params_.min_outer_px) {
    res.state = kInvalid;
    res.reason = "too few valid shell pixels outside the path (" + std::to_string(res.outer_px) + " < " +
                 std::to_string(params_.min_outer_px) + ")";
  } else {
    res.state = std::abs(res.d_mean_mm) > params_.threshold_mm ? kDetachable : kNonDetachable;
  }
  stage("classify");
  if (with_masks) {
    res.residual = residual;
    res.inner_mask = inner_mask;
    res.outer_mask = outer_mask;
    res.labels = markers;
  }
  return finish(res);
}

}  // namespace ards
