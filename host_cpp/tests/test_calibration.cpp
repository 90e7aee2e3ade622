// Calibration loading, validation and the rectification derived from it.
#include <gtest/gtest.h>

#include <cstdio>
#include <stdexcept>
#include <string>

#include "ards/calibration.hpp"
#include "test_support.hpp"

namespace {

std::string tmp_file(const char* name) { return ::testing::TempDir() + "/" + name; }

std::string load_error(const std::string& path) {
  try {
    ards::StereoCalibration::load(path);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Calibration, RoundTripsThroughYaml) {
  const auto rig = ards::test::parallel_rig();
  const std::string path = tmp_file("rig.yaml");
  ards::test::write_yaml(rig, path);
  const auto c = ards::StereoCalibration::load(path);
  EXPECT_EQ(c.image_size, cv::Size(ards::test::kWidth, ards::test::kHeight));
  EXPECT_NEAR(c.baseline_mm(), ards::test::kBaseline, 1e-9);
  EXPECT_DOUBLE_EQ(c.K1.at<double>(0, 0), ards::test::kFocal);
  EXPECT_DOUBLE_EQ(c.T_task_cam(2, 3), ards::test::kDistance);
}

TEST(Calibration, MissingKeyIsNamed) {
  const auto rig = ards::test::parallel_rig();
  const std::string path = tmp_file("no_t.yaml");
  ards::test::write_yaml(rig, path, "T");
  EXPECT_NE(load_error(path).find("no 'T'"), std::string::npos) << load_error(path);
  ards::test::write_yaml(rig, path, "image_width");
  EXPECT_NE(load_error(path).find("image_width"), std::string::npos);
  EXPECT_NE(load_error(tmp_file("does_not_exist.yaml")).find("cannot open"), std::string::npos);
}

TEST(Calibration, BadValuesAreRefused) {
  auto rig = ards::test::parallel_rig();
  rig.R.at<double>(0, 0) = 2.0;
  EXPECT_THROW(rig.validate(), std::invalid_argument);
  rig = ards::test::parallel_rig();
  rig.T = cv::Mat::zeros(3, 1, CV_64F);
  EXPECT_THROW(rig.validate(), std::invalid_argument);
  rig = ards::test::parallel_rig();
  rig.D1 = cv::Mat::zeros(1, 3, CV_64F);
  EXPECT_THROW(rig.validate(), std::invalid_argument);
}

TEST(Rectification, DepthAndDisparityAreInverse) {
  const ards::Rectification r(ards::test::parallel_rig());
  EXPECT_NEAR(r.baseline_mm(), ards::test::kBaseline, 1e-6);
  for (double z : {450.0, 500.0, 550.0})
    EXPECT_NEAR(r.depth_from_disparity(r.disparity_from_depth(z)), z, 1e-9);
  // The task origin lies 500 mm in front of the left camera, on its axis.
  const cv::Vec3d p = r.task_to_rectified(cv::Vec3d(0, 0, 0));
  EXPECT_NEAR(p[2], ards::test::kDistance, 1e-6);
  const cv::Point2d px = r.project_task(cv::Vec3d(1.0, 0, 0));  // 1 mm along task x
  const cv::Point2d c0 = r.project_task(cv::Vec3d(0, 0, 0));
  EXPECT_NEAR(px.x - c0.x, r.focal_px() / ards::test::kDistance, 1e-6);
}

TEST(Rectification, ImageOfTheWrongSizeIsRefused) {
  const ards::Rectification r(ards::test::parallel_rig());
  cv::Mat small(100, 200, CV_8UC3, cv::Scalar::all(0)), out;
  try {
    r.rectify_left(small, cv::Rect(0, 0, 10, 10), out);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("left image is 200x100 but the calibration is for 640x480"),
              std::string::npos)
        << e.what();
  }
  cv::Mat wrong_type(ards::test::kHeight, ards::test::kWidth, CV_32F, cv::Scalar(0));
  EXPECT_THROW(r.rectify_left(wrong_type, cv::Rect(0, 0, 10, 10), out), std::invalid_argument);
}
