// The Deflection Detector end to end on a synthetic parallel rig with analytic textures.
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "ards/deflection.hpp"
#include "test_support.hpp"

namespace {

using ards::test::kHeight;
using ards::test::kWidth;

// An eggshell-coloured BGR image (H ~15, S ~110, V 125..175) from a grey texture.
cv::Mat shell_colour(const cv::Mat& grey) {
  cv::Mat g = grey * 0.4 + 150.0 - 0.4 * 128.0;
  cv::Mat b = g * 0.57, gr = g * 0.79, out, out8;
  cv::merge(std::vector<cv::Mat>{b, gr, g}, out);
  out.convertTo(out8, CV_8UC3);
  return out8;
}

struct Pair {
  cv::Mat left, right;
};

constexpr double kPathPx = 128.0;  // the 4 mm path at 500 mm with f = 16000 px

// The flap (inside the path, a disc around the image centre) at disparity d0 + flap_px, the
// groove (a pale ring, 8 px wide) painted on the path in both images.
Pair frame(double d0, double flap_px) {
  const double cx = (kWidth - 1) / 2.0, cy = (kHeight - 1) / 2.0;
  // Right pixel x shows the surface the left sees near x + d0.
  auto radius = [&](double x, double y) { return std::hypot(x - cx, y - cy); };
  cv::Mat L, R;
  ards::test::render_pair([&](int x, int y) { return d0 + (radius(x + d0, y) < kPathPx ? flap_px : 0.0); }, L,
                          R);
  Pair p{shell_colour(L), shell_colour(R)};
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x) {
      if (std::abs(radius(x, y) - kPathPx) < 4.0) p.left.at<cv::Vec3b>(y, x) = cv::Vec3b(205, 200, 212);
      if (std::abs(radius(x + d0, y) - kPathPx) < 4.0) p.right.at<cv::Vec3b>(y, x) = cv::Vec3b(205, 200, 212);
    }
  return p;
}

double base_disparity() {
  return ards::Rectification(ards::test::parallel_rig()).disparity_from_depth(ards::test::kDistance);
}

ards::DetectorParams params() {
  ards::DetectorParams p;
  p.crop_half_size_mm = 5.5;
  p.min_inner_px = 500;
  p.min_outer_px = 500;
  return p;
}

}  // namespace

TEST(Detector, FlapFartherAwayIsDetachableWithTheRightSign) {
  ards::DeflectionDetector det(ards::test::parallel_rig(), params());
  const double d0 = base_disparity();
  const Pair initial = frame(d0, 0.0);
  det.set_baseline(initial.left, initial.right);
  const ards::Rectification& r = det.rectification();
  // The flap 0.2 px less disparity: farther away by about 1.6 mm (1 px is ~8 mm on this rig).
  const double expected = r.depth_from_disparity(d0 - 0.2) - r.depth_from_disparity(d0);
  const Pair pressed = frame(d0, -0.2);
  const auto res = det.process(pressed.left, pressed.right, true);
  EXPECT_EQ(res.state, ards::kDetachable) << res.reason;
  EXPECT_NEAR(res.d_mean_mm, expected, 0.05 * expected);
  EXPECT_NEAR(res.outer_mean_mm, 0.0, 0.05);
  EXPECT_GT(res.inner_px, 10000);
  EXPECT_EQ(res.residual.size(), res.crop.size());
  EXPECT_EQ(cv::countNonZero(res.inner_mask & res.outer_mask), 0);

  const Pair still = frame(d0, 0.0);
  const auto same = det.process(still.left, still.right);
  EXPECT_EQ(same.state, ards::kNonDetachable);
  EXPECT_LT(std::abs(same.d_mean_mm), 0.05);  // 0.006 px
}

TEST(Detector, PathOutOfViewIsInvalid) {
  // The task frame (and so the path) 40 mm to the side: nothing of it is in the image.
  ards::DeflectionDetector det(ards::test::parallel_rig(40.0), params());
  EXPECT_EQ(det.crop().area(), 0);
  const Pair p = frame(base_disparity(), 0.0);
  det.set_baseline(p.left, p.right);
  const auto res = det.process(p.left, p.right);
  EXPECT_EQ(res.state, ards::kInvalid);
  EXPECT_NE(res.reason.find("out of the camera's view"), std::string::npos);
}

TEST(Detector, NoBaselineIsAnError) {
  ards::DeflectionDetector det(ards::test::parallel_rig(), params());
  const Pair p = frame(base_disparity(), 0.0);
  EXPECT_THROW(det.process(p.left, p.right), std::logic_error);
}

TEST(Detector, ParamsAreValidatedWithFieldNames) {
  ards::DetectorParams p;
  p.crop_half_size_mm = 4.0;
  try {
    p.validate();
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("crop.half_size_mm = 4"), std::string::npos) << e.what();
  }
  p = ards::DetectorParams();
  p.shell.s_lo = 300;
  EXPECT_THROW(p.validate(), std::invalid_argument);
}

TEST(Detector, OuterWidthKeepsTheOuterAreaToARimAroundThePath) {
  ards::DetectorParams wide = params();
  ards::DetectorParams rim = params();
  rim.outer_width_mm = 0.6;
  ards::DeflectionDetector all(ards::test::parallel_rig(), wide), ring(ards::test::parallel_rig(), rim);
  const Pair p = frame(base_disparity(), 0.0);
  all.set_baseline(p.left, p.right);
  ring.set_baseline(p.left, p.right);
  const auto a = all.process(p.left, p.right, true);
  const auto r = ring.process(p.left, p.right, true);
  ASSERT_NE(r.state, ards::kInvalid) << r.reason;
  EXPECT_LT(r.outer_px, 0.7 * a.outer_px);
  EXPECT_EQ(r.inner_px, a.inner_px);
  // Every outer pixel lies within radius + margin + width (one pixel of polygon rounding).
  const double reach_px =
      ring.path_radius_px() + (rim.outer_margin_mm + rim.outer_width_mm) * ring.px_per_mm();
  const cv::Point2d c = ring.path_centre_px() - cv::Point2d(r.crop.tl());
  double farthest = 0;
  for (int y = 0; y < r.outer_mask.rows; ++y)
    for (int x = 0; x < r.outer_mask.cols; ++x)
      if (r.outer_mask.at<uint8_t>(y, x)) farthest = std::max(farthest, std::hypot(x - c.x, y - c.y));
  EXPECT_GT(farthest, ring.path_radius_px());
  EXPECT_LE(farthest, reach_px + 1.5);
  rim.outer_width_mm = -1;
  EXPECT_THROW(rim.validate(), std::invalid_argument);
}
