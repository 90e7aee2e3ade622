// SGBM on a region plus its margin and the sub-pixel refinement, on analytic images with an
// exact sub-pixel truth.
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <cmath>
#include <stdexcept>
#include <string>

#include "ards/stereo.hpp"
#include "test_support.hpp"

namespace {

// Mean and max absolute error of the finite values of `d` against `truth`, and their count.
struct Err {
  double mean_abs = 0, max_abs = 0;
  int n = 0;
};
Err error(const cv::Mat& d, double truth) {
  Err e;
  for (int y = 0; y < d.rows; ++y)
    for (int x = 0; x < d.cols; ++x) {
      const float v = d.at<float>(y, x);
      if (!std::isfinite(v)) continue;
      const double a = std::abs(v - truth);
      e.mean_abs += a;
      e.max_abs = std::max(e.max_abs, a);
      ++e.n;
    }
  if (e.n) e.mean_abs /= e.n;
  return e;
}

ards::MatchRegion region(int min_d = -8, int num_d = 32) {
  return ards::plan_region(cv::Rect(200, 150, 200, 150), cv::Size(ards::test::kWidth, ards::test::kHeight),
                           min_d, num_d, 7);
}

}  // namespace

TEST(PlanRegion, MarginsCoverTheDisparityRange) {
  const auto r = region(10, 32);
  EXPECT_EQ(r.out, cv::Rect(200, 150, 200, 150));
  EXPECT_EQ(r.work.x, 200 - (10 + 32 - 1) - 7);
  EXPECT_EQ(r.work.x + r.work.width, 400 + 7);
  EXPECT_EQ(r.work.y, 143);
  const auto neg = region(-20, 16);
  EXPECT_EQ(neg.work.x + neg.work.width, 400 + 20 + 7);
  const auto clipped = ards::plan_region(cv::Rect(-50, -50, 100, 100), cv::Size(640, 480), 0, 16, 5);
  EXPECT_EQ(clipped.out, cv::Rect(0, 0, 50, 50));
  EXPECT_EQ(clipped.work.x, 0);
}

class Refine : public ::testing::TestWithParam<double> {};

TEST_P(Refine, RecoversSubPixelDisparityWithoutLocking) {
  const double truth = GetParam();
  const auto r = region();
  cv::Mat L, R;
  ards::test::render_pair([&](int, int) { return truth; }, L, R);
  const cv::Mat lw = L(r.work).clone(), rw = R(r.work).clone();
  // Start from the nearest whole pixel, as SGBM's integer part would.
  cv::Mat init(r.out.size(), CV_32F, cv::Scalar(std::round(truth)));
  ards::RefineParams p;
  const cv::Mat d = ards::refine_disparity(lw, rw, r, init, p, 1);
  const Err e = error(d, truth);
  EXPECT_GT(e.n, static_cast<int>(0.99 * r.out.area()));
  EXPECT_LT(e.mean_abs, 0.01) << "disparity " << truth;
}

INSTANTIATE_TEST_SUITE_P(Fractions, Refine, ::testing::Values(3.0, 3.25, 3.5, 3.75, -2.4));

TEST(RefineCoarseToFine, ReachesAChangeOfSeveralPixels) {
  const auto r = region();
  cv::Mat L, R;
  ards::test::render_pair([](int, int) { return 6.3; }, L, R);
  cv::Mat init(r.out.size(), CV_32F, cv::Scalar(3.0));  // 3.3 px away
  ards::RefineParams p;
  const cv::Mat d = ards::refine_disparity(L(r.work).clone(), R(r.work).clone(), r, init, p, 2);
  const Err e = error(d, 6.3);
  EXPECT_GT(e.n, static_cast<int>(0.95 * r.out.area()));
  EXPECT_LT(e.mean_abs, 0.02);
}

TEST(Refine, TexturelessImagesAreInvalid) {
  const auto r = region();
  cv::Mat flat(r.work.size(), CV_32F, cv::Scalar(128)), noise(r.work.size(), CV_32F), L, R;
  cv::randn(noise, 0, 2.0);
  L = flat + noise;
  cv::randn(noise, 0, 2.0);
  R = flat + noise;
  cv::Mat init(r.out.size(), CV_32F, cv::Scalar(0));
  const cv::Mat d = ards::refine_disparity(L, R, r, init, ards::RefineParams(), 1);
  EXPECT_LT(cv::countNonZero(d == d), r.out.area() / 20);  // NaN != NaN
}

TEST(Sgbm, FindsTheDisparityInsideTheRegion) {
  const auto r = region(-8, 32);
  cv::Mat L, R, l8, r8;
  ards::test::render_pair([](int, int) { return 5.0; }, L, R);
  L(r.work).convertTo(l8, CV_8U);
  R(r.work).convertTo(r8, CV_8U);
  const cv::Mat d = ards::sgbm_disparity(l8, r8, r, ards::SgbmParams());
  ASSERT_EQ(d.size(), r.out.size());
  const Err e = error(d, 5.0);
  EXPECT_GT(e.n, static_cast<int>(0.9 * r.out.area()));
  EXPECT_LT(e.mean_abs, 0.3);
}

TEST(Sgbm, RegionSqueezedAtTheBorderGivesNoDisparity) {
  const auto r = ards::plan_region(cv::Rect(0, 100, 20, 50), cv::Size(640, 480), 100, 64, 5);
  cv::Mat l8(r.work.size(), CV_8U, cv::Scalar(100)), r8 = l8.clone();
  const cv::Mat d = ards::sgbm_disparity(l8, r8, r, ards::SgbmParams());
  EXPECT_EQ(cv::countNonZero(d == d), 0);
}

TEST(Params, BadValuesNameTheField) {
  ards::SgbmParams s;
  s.block_size = 4;
  try {
    s.validate();
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("stereo.sgbm.block_size = 4"), std::string::npos) << e.what();
  }
  ards::RefineParams p;
  p.window_radius = 0;
  EXPECT_THROW(p.validate(), std::invalid_argument);
}

TEST(DepthEstimator, DepthOfAPlaneFromRawImages) {
  // Parallel rig: raw == rectified, d = f B / Z. A plane at a depth between whole pixels.
  const auto rig = ards::test::parallel_rig();
  ards::DepthEstimator est(rig, ards::SgbmParams(), ards::RefineParams());
  const double d = std::floor(est.rectification().disparity_from_depth(500.0)) + 0.37;
  const double z_true = est.rectification().depth_from_disparity(d);
  cv::Mat L, R, l8, r8;
  ards::test::render_pair([&](int, int) { return d; }, L, R);
  L.convertTo(l8, CV_8U);
  R.convertTo(r8, CV_8U);
  const cv::Mat z = est.depth(l8, r8, cv::Rect(200, 150, 240, 180));
  ASSERT_EQ(z.size(), cv::Size(240, 180));
  const Err e = error(z, z_true);
  EXPECT_GT(e.n, static_cast<int>(0.95 * z.total()));
  // 1 px of disparity is ~8 mm here; 0.01 px is 0.08 mm.
  EXPECT_LT(e.mean_abs, 0.08);
}
