#include "ards/calibration.hpp"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace ards {
namespace {

[[noreturn]] void fail(const std::string& origin, const std::string& what) {
  throw std::invalid_argument(origin + ": " + what);
}

cv::Mat read_mat(const cv::FileStorage& fs, const char* key, const std::string& origin) {
  cv::FileNode node = fs[key];
  if (node.empty()) fail(origin, std::string("no '") + key + "' in the calibration");
  cv::Mat m;
  try {
    node >> m;
  } catch (const cv::Exception&) {
    fail(origin, std::string("'") + key + "' is not a matrix");
  }
  if (m.empty()) fail(origin, std::string("'") + key + "' is not a matrix");
  cv::Mat out;
  m.convertTo(out, CV_64F);
  return out;
}

int read_int(const cv::FileStorage& fs, const char* key, const std::string& origin) {
  cv::FileNode node = fs[key];
  if (node.empty() || !(node.isInt() || node.isReal())) {
    fail(origin, std::string("no integer '") + key + "' in the calibration");
  }
  return static_cast<int>(node.real());
}

std::string shape(const cv::Mat& m) { return std::to_string(m.rows) + "x" + std::to_string(m.cols); }

}  // namespace

StereoCalibration StereoCalibration::load(const std::string& path) {
  cv::FileStorage fs;
  try {
    if (!fs.open(path, cv::FileStorage::READ)) fail(path, "cannot open the calibration file");
  } catch (const cv::Exception& e) {
    fail(path, std::string("not an OpenCV FileStorage file (") + e.err + ")");
  }
  StereoCalibration c;
  c.K1 = read_mat(fs, "K1", path);
  c.D1 = read_mat(fs, "D1", path);
  c.K2 = read_mat(fs, "K2", path);
  c.D2 = read_mat(fs, "D2", path);
  c.R = read_mat(fs, "R", path);
  c.T = read_mat(fs, "T", path);
  c.image_size = cv::Size(read_int(fs, "image_width", path), read_int(fs, "image_height", path));
  cv::Mat t = read_mat(fs, "T_task_cam", path);
  if (t.rows != 4 || t.cols != 4) fail(path, "T_task_cam must be 4x4, not " + shape(t));
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) c.T_task_cam(i, j) = t.at<double>(i, j);
  c.D1 = c.D1.reshape(1, 1);
  c.D2 = c.D2.reshape(1, 1);
  c.T = c.T.reshape(1, 3);
  c.validate(path);
  return c;
}

void StereoCalibration::validate(const std::string& origin) const {
  auto check_k = [&](const cv::Mat& k, const char* name) {
    if (k.rows != 3 || k.cols != 3) fail(origin, std::string(name) + " must be 3x3, not " + shape(k));
    if (!(k.at<double>(0, 0) > 0 && k.at<double>(1, 1) > 0))
      fail(origin, std::string(name) + " has a non-positive focal length");
  };
  auto check_d = [&](const cv::Mat& d, const char* name) {
    const int n = static_cast<int>(d.total());
    if (!(n == 4 || n == 5 || n == 8 || n == 12 || n == 14))
      fail(origin, std::string(name) + " must have 4, 5, 8, 12 or 14 coefficients, not " + std::to_string(n));
  };
  check_k(K1, "K1");
  check_k(K2, "K2");
  check_d(D1, "D1");
  check_d(D2, "D2");
  if (R.rows != 3 || R.cols != 3) fail(origin, "R must be 3x3, not " + shape(R));
  if (T.total() != 3) fail(origin, "T must have 3 elements, not " + std::to_string(T.total()));
  cv::Mat should_be_eye = R * R.t();
  if (cv::norm(should_be_eye, cv::Mat::eye(3, 3, CV_64F), cv::NORM_INF) > 1e-6 || cv::determinant(R) < 0)
    fail(origin, "R is not a rotation matrix");
  if (!(baseline_mm() > 0)) fail(origin, "T is zero: the cameras have no baseline");
  if (image_size.width <= 0 || image_size.height <= 0)
    fail(origin, "image size " + std::to_string(image_size.width) + "x" + std::to_string(image_size.height) +
                     " is not positive");
}

double StereoCalibration::baseline_mm() const { return T.empty() ? 0.0 : cv::norm(T); }

Rectification::Rectification(const StereoCalibration& calib) : calib_(calib) {
  calib_.validate();
  cv::stereoRectify(calib_.K1, calib_.D1, calib_.K2, calib_.D2, calib_.image_size, calib_.R, calib_.T, R1_,
                    R2_, P1_, P2_, Q_, /*flags=*/0, /*alpha=*/0.0, calib_.image_size);
  if (std::abs(P2_.at<double>(1, 3)) > 1e-6 * std::abs(P2_.at<double>(0, 3)))
    throw std::invalid_argument(
        "calibration: the cameras are stacked vertically; only a horizontal rig is supported");
  f_ = P1_.at<double>(0, 0);
  baseline_ = std::abs(P2_.at<double>(0, 3) / P2_.at<double>(0, 0));
  dc_ = P1_.at<double>(0, 2) - P2_.at<double>(0, 2);
  cv::initUndistortRectifyMap(calib_.K1, calib_.D1, R1_, P1_, calib_.image_size, CV_16SC2, map1a_, map1b_);
  cv::initUndistortRectifyMap(calib_.K2, calib_.D2, R2_, P2_, calib_.image_size, CV_16SC2, map2a_, map2b_);
  T_cam_task_ = calib_.T_task_cam.inv();
}

cv::Vec3d Rectification::task_to_rectified(const cv::Vec3d& p) const {
  const cv::Vec4d pc = T_cam_task_ * cv::Vec4d(p[0], p[1], p[2], 1.0);
  cv::Mat v = R1_ * (cv::Mat_<double>(3, 1) << pc[0], pc[1], pc[2]);
  return {v.at<double>(0), v.at<double>(1), v.at<double>(2)};
}

cv::Point2d Rectification::project_task(const cv::Vec3d& p_task) const {
  const cv::Vec3d p = task_to_rectified(p_task);
  return {f_ * p[0] / p[2] + P1_.at<double>(0, 2), f_ * p[1] / p[2] + P1_.at<double>(1, 2)};
}

void Rectification::check_image(const cv::Mat& img, const char* what) const {
  if (img.empty()) throw std::invalid_argument(std::string(what) + " image is empty");
  if (img.depth() != CV_8U || (img.channels() != 3 && img.channels() != 1))
    throw std::invalid_argument(std::string(what) + " image must be 8-bit BGR or grey");
  if (img.size() != calib_.image_size) {
    std::ostringstream msg;
    msg << what << " image is " << img.cols << "x" << img.rows << " but the calibration is for "
        << calib_.image_size.width << "x" << calib_.image_size.height;
    throw std::invalid_argument(msg.str());
  }
}

void Rectification::rectify(const cv::Mat& raw, const cv::Mat& m1, const cv::Mat& m2, const cv::Rect& roi,
                            cv::Mat& out, const char* what) const {
  check_image(raw, what);
  const cv::Rect r = roi & cv::Rect(cv::Point(0, 0), calib_.image_size);
  if (r.area() == 0) throw std::invalid_argument(std::string(what) + ": empty rectification region");
  cv::remap(raw, out, m1(r), m2(r), cv::INTER_LINEAR, cv::BORDER_CONSTANT);
}

void Rectification::rectify_left(const cv::Mat& raw, const cv::Rect& roi, cv::Mat& out) const {
  rectify(raw, map1a_, map1b_, roi, out, "left");
}

void Rectification::rectify_right(const cv::Mat& raw, const cv::Rect& roi, cv::Mat& out) const {
  rectify(raw, map2a_, map2b_, roi, out, "right");
}

}  // namespace ards
