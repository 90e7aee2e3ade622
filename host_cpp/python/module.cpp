// pybind11 module ards._host: the C++ vision core for Python (ards.vision is the API to use).
// Images cross as numpy arrays (ndarray.hpp); the GIL is released while C++ works.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <optional>
#include <tuple>

#include "ards/build_info.hpp"
#include "ards/calibration.hpp"
#include "ards/deflection.hpp"
#include "ards/stereo.hpp"
#include "ndarray.hpp"

namespace py = pybind11;
using ards::pycv::to_numpy;
using ards::pycv::view_of;

namespace {

using Roi = std::optional<std::tuple<int, int, int, int>>;

cv::Rect to_rect(const Roi& roi) {
  if (!roi) return cv::Rect();
  const auto [x, y, w, h] = *roi;
  if (w <= 0 || h <= 0) throw py::value_error("roi: width and height must be positive");
  return cv::Rect(x, y, w, h);
}

py::tuple rect_tuple(const cv::Rect& r) { return py::make_tuple(r.x, r.y, r.width, r.height); }

py::array mat_copy(const cv::Mat& m) { return to_numpy(m.clone()); }

const std::vector<int> kImageChannels{3, 1};

}  // namespace

PYBIND11_MODULE(_host, m) {
  m.doc() = "ARDS C++ vision core (stereo depth, deflection detector). Use ards.vision.";
  m.def("build_info", &ards::build_info, "Library versions this module was built against.");
  m.def("set_num_threads", &cv::setNumThreads, py::arg("n"),
        "Threads OpenCV's C++ core may use (the vision core's own loops follow it too).");
  m.def("get_num_threads", &cv::getNumThreads);

  py::class_<ards::StereoCalibration>(m, "StereoCalibration")
      .def_static("load", &ards::StereoCalibration::load, py::arg("path"),
                  "Read and validate an OpenCV FileStorage calibration (ValueError names the problem).")
      .def_property_readonly("image_size",
                             [](const ards::StereoCalibration& c) {
                               return py::make_tuple(c.image_size.width, c.image_size.height);
                             })
      .def_property_readonly("baseline_mm", &ards::StereoCalibration::baseline_mm)
      .def_property_readonly("K1", [](const ards::StereoCalibration& c) { return mat_copy(c.K1); })
      .def_property_readonly("D1", [](const ards::StereoCalibration& c) { return mat_copy(c.D1); })
      .def_property_readonly("K2", [](const ards::StereoCalibration& c) { return mat_copy(c.K2); })
      .def_property_readonly("D2", [](const ards::StereoCalibration& c) { return mat_copy(c.D2); })
      .def_property_readonly("R", [](const ards::StereoCalibration& c) { return mat_copy(c.R); })
      .def_property_readonly("T", [](const ards::StereoCalibration& c) { return mat_copy(c.T); })
      .def_property_readonly(
          "T_task_cam", [](const ards::StereoCalibration& c) { return mat_copy(cv::Mat(c.T_task_cam)); });

  py::class_<ards::Rectification>(m, "Rectification")
      .def(py::init<const ards::StereoCalibration&>(), py::arg("calib"))
      .def_property_readonly("R1", [](const ards::Rectification& r) { return mat_copy(r.R1()); })
      .def_property_readonly("R2", [](const ards::Rectification& r) { return mat_copy(r.R2()); })
      .def_property_readonly("P1", [](const ards::Rectification& r) { return mat_copy(r.P1()); })
      .def_property_readonly("P2", [](const ards::Rectification& r) { return mat_copy(r.P2()); })
      .def_property_readonly("Q", [](const ards::Rectification& r) { return mat_copy(r.Q()); })
      .def_property_readonly("focal_px", &ards::Rectification::focal_px)
      .def_property_readonly("baseline_mm", &ards::Rectification::baseline_mm)
      .def_property_readonly("disparity_offset", &ards::Rectification::disparity_offset)
      .def("depth_from_disparity", &ards::Rectification::depth_from_disparity, py::arg("disparity"))
      .def("disparity_from_depth", &ards::Rectification::disparity_from_depth, py::arg("depth_mm"))
      .def(
          "project_task",
          [](const ards::Rectification& r, std::tuple<double, double, double> p) {
            const auto q = r.project_task(cv::Vec3d(std::get<0>(p), std::get<1>(p), std::get<2>(p)));
            return py::make_tuple(q.x, q.y);
          },
          py::arg("point_task_mm"), "Rectified left pixel (x, y) of a task-frame point.")
      .def(
          "rectify_left",
          [](const ards::Rectification& r, const py::handle& img) {
            auto v = view_of<uint8_t>(img, kImageChannels, "image");
            cv::Mat out;
            {
              py::gil_scoped_release nogil;
              r.rectify_left(v.mat, cv::Rect(cv::Point(0, 0), r.image_size()), out);
            }
            return to_numpy(out);
          },
          py::arg("image"))
      .def(
          "rectify_right",
          [](const ards::Rectification& r, const py::handle& img) {
            auto v = view_of<uint8_t>(img, kImageChannels, "image");
            cv::Mat out;
            {
              py::gil_scoped_release nogil;
              r.rectify_right(v.mat, cv::Rect(cv::Point(0, 0), r.image_size()), out);
            }
            return to_numpy(out);
          },
          py::arg("image"));

  py::class_<ards::SgbmParams>(m, "SgbmParams")
      .def(py::init<>())
      .def_readwrite("mode", &ards::SgbmParams::mode)
      .def_readwrite("block_size", &ards::SgbmParams::block_size)
      .def_readwrite("num_disparities", &ards::SgbmParams::num_disparities)
      .def_readwrite("auto_min_disparity", &ards::SgbmParams::auto_min_disparity)
      .def_readwrite("min_disparity", &ards::SgbmParams::min_disparity)
      .def_readwrite("p1", &ards::SgbmParams::p1)
      .def_readwrite("p2", &ards::SgbmParams::p2)
      .def_readwrite("disp12_max_diff", &ards::SgbmParams::disp12_max_diff)
      .def_readwrite("pre_filter_cap", &ards::SgbmParams::pre_filter_cap)
      .def_readwrite("uniqueness_ratio", &ards::SgbmParams::uniqueness_ratio)
      .def_readwrite("speckle_window_size", &ards::SgbmParams::speckle_window_size)
      .def_readwrite("speckle_range", &ards::SgbmParams::speckle_range)
      .def("validate", &ards::SgbmParams::validate);

  py::class_<ards::RefineParams>(m, "RefineParams")
      .def(py::init<>())
      .def_readwrite("enabled", &ards::RefineParams::enabled)
      .def_readwrite("window_radius", &ards::RefineParams::window_radius)
      .def_readwrite("iterations", &ards::RefineParams::iterations)
      .def_readwrite("pyramid_levels", &ards::RefineParams::pyramid_levels)
      .def_readwrite("lanczos", &ards::RefineParams::lanczos)
      .def_readwrite("max_error_ratio", &ards::RefineParams::max_error_ratio)
      .def_readwrite("min_variance", &ards::RefineParams::min_variance)
      .def_readwrite("max_change_px", &ards::RefineParams::max_change_px)
      .def_readwrite("prefilter_sigma", &ards::RefineParams::prefilter_sigma)
      .def("validate", &ards::RefineParams::validate);

  py::class_<ards::HsvRange>(m, "HsvRange")
      .def(py::init([](int h_lo, int s_lo, int v_lo, int h_hi, int s_hi, int v_hi) {
             return ards::HsvRange{h_lo, s_lo, v_lo, h_hi, s_hi, v_hi};
           }),
           py::arg("h_lo"), py::arg("s_lo"), py::arg("v_lo"), py::arg("h_hi"), py::arg("s_hi"),
           py::arg("v_hi"))
      .def_readwrite("h_lo", &ards::HsvRange::h_lo)
      .def_readwrite("s_lo", &ards::HsvRange::s_lo)
      .def_readwrite("v_lo", &ards::HsvRange::v_lo)
      .def_readwrite("h_hi", &ards::HsvRange::h_hi)
      .def_readwrite("s_hi", &ards::HsvRange::s_hi)
      .def_readwrite("v_hi", &ards::HsvRange::v_hi);

  py::class_<ards::DetectorParams>(m, "DetectorParams")
      .def(py::init<>())
      .def_readwrite("path_from_task", &ards::DetectorParams::path_from_task)
      .def_property(
          "path_centre_task",
          [](const ards::DetectorParams& p) {
            return py::make_tuple(p.path_centre_task[0], p.path_centre_task[1], p.path_centre_task[2]);
          },
          [](ards::DetectorParams& p, std::tuple<double, double, double> v) {
            p.path_centre_task = cv::Vec3d(std::get<0>(v), std::get<1>(v), std::get<2>(v));
          })
      .def_readwrite("path_radius_mm", &ards::DetectorParams::path_radius_mm)
      .def_property(
          "path_centre_px",
          [](const ards::DetectorParams& p) {
            return py::make_tuple(p.path_centre_px.x, p.path_centre_px.y);
          },
          [](ards::DetectorParams& p, std::tuple<double, double> v) {
            p.path_centre_px = cv::Point2d(std::get<0>(v), std::get<1>(v));
          })
      .def_readwrite("path_radius_px", &ards::DetectorParams::path_radius_px)
      .def_readwrite("crop_half_size_mm", &ards::DetectorParams::crop_half_size_mm)
      .def_readwrite("sgbm", &ards::DetectorParams::sgbm)
      .def_readwrite("refine", &ards::DetectorParams::refine)
      .def_readwrite("restart_valid_ratio", &ards::DetectorParams::restart_valid_ratio)
      .def_readwrite("shell", &ards::DetectorParams::shell)
      .def_readwrite("exclude", &ards::DetectorParams::exclude)
      .def_readwrite("erode_px", &ards::DetectorParams::erode_px)
      .def_readwrite("inner_margin_mm", &ards::DetectorParams::inner_margin_mm)
      .def_readwrite("outer_margin_mm", &ards::DetectorParams::outer_margin_mm)
      .def_readwrite("outer_width_mm", &ards::DetectorParams::outer_width_mm)
      .def_readwrite("check_right_view", &ards::DetectorParams::check_right_view)
      .def_readwrite("threshold_mm", &ards::DetectorParams::threshold_mm)
      .def_readwrite("min_inner_px", &ards::DetectorParams::min_inner_px)
      .def_readwrite("min_outer_px", &ards::DetectorParams::min_outer_px)
      .def_readwrite("outlier_mm", &ards::DetectorParams::outlier_mm)
      .def("validate", &ards::DetectorParams::validate);

  py::class_<ards::DeflectionResult>(m, "DeflectionResult")
      .def_readonly("state", &ards::DeflectionResult::state)
      .def_readonly("inner_mean_mm", &ards::DeflectionResult::inner_mean_mm)
      .def_readonly("outer_mean_mm", &ards::DeflectionResult::outer_mean_mm)
      .def_readonly("d_mean_mm", &ards::DeflectionResult::d_mean_mm)
      .def_readonly("threshold_mm", &ards::DeflectionResult::threshold_mm)
      .def_readonly("inner_px", &ards::DeflectionResult::inner_px)
      .def_readonly("outer_px", &ards::DeflectionResult::outer_px)
      .def_readonly("valid_fraction", &ards::DeflectionResult::valid_fraction)
      .def_readonly("processing_ms", &ards::DeflectionResult::processing_ms)
      .def_readonly("restarted", &ards::DeflectionResult::restarted)
      .def_readonly("reason", &ards::DeflectionResult::reason)
      .def_property_readonly("stage_ms",
                             [](const ards::DeflectionResult& r) {
                               py::dict d;
                               for (const auto& [k, v] : r.stage_ms) d[py::str(k)] = v;
                               return d;
                             })
      .def_property_readonly("stage_cpu_ms",
                             [](const ards::DeflectionResult& r) {
                               py::dict d;
                               for (const auto& [k, v] : r.stage_cpu_ms) d[py::str(k)] = v;
                               return d;
                             })
      .def_property_readonly("crop", [](const ards::DeflectionResult& r) { return rect_tuple(r.crop); })
      .def_property_readonly("residual", [](const ards::DeflectionResult& r) { return to_numpy(r.residual); })
      .def_property_readonly("inner_mask",
                             [](const ards::DeflectionResult& r) { return to_numpy(r.inner_mask); })
      .def_property_readonly("outer_mask",
                             [](const ards::DeflectionResult& r) { return to_numpy(r.outer_mask); })
      .def_property_readonly("labels", [](const ards::DeflectionResult& r) { return to_numpy(r.labels); });

  py::class_<ards::DepthEstimator>(m, "DepthEstimator")
      .def(py::init<const ards::StereoCalibration&, const ards::SgbmParams&, const ards::RefineParams&>(),
           py::arg("calib"), py::arg("sgbm"), py::arg("refine"))
      .def_property_readonly("rectification", &ards::DepthEstimator::rectification,
                             py::return_value_policy::reference_internal)
      .def(
          "depth",
          [](const ards::DepthEstimator& e, const py::handle& left, const py::handle& right, const Roi& roi) {
            auto l = view_of<uint8_t>(left, kImageChannels, "left");
            auto r = view_of<uint8_t>(right, kImageChannels, "right");
            cv::Mat z;
            {
              py::gil_scoped_release nogil;
              z = e.depth(l.mat, r.mat, to_rect(roi));
            }
            return to_numpy(z);
          },
          py::arg("left"), py::arg("right"), py::arg("roi") = py::none())
      .def(
          "disparity",
          [](const ards::DepthEstimator& e, const py::handle& left, const py::handle& right, const Roi& roi) {
            auto l = view_of<uint8_t>(left, kImageChannels, "left");
            auto r = view_of<uint8_t>(right, kImageChannels, "right");
            cv::Mat d;
            {
              py::gil_scoped_release nogil;
              d = e.disparity(l.mat, r.mat, to_rect(roi));
            }
            return to_numpy(d);
          },
          py::arg("left"), py::arg("right"), py::arg("roi") = py::none());

  py::class_<ards::DeflectionDetector>(m, "DeflectionDetector")
      .def(py::init<const ards::StereoCalibration&, const ards::DetectorParams&>(), py::arg("calib"),
           py::arg("params"))
      .def(
          "set_baseline",
          [](ards::DeflectionDetector& d, const py::handle& left, const py::handle& right) {
            auto l = view_of<uint8_t>(left, {3}, "left");
            auto r = view_of<uint8_t>(right, {3}, "right");
            py::gil_scoped_release nogil;
            d.set_baseline(l.mat, r.mat);
          },
          py::arg("left"), py::arg("right"))
      .def_property_readonly("has_baseline", &ards::DeflectionDetector::has_baseline)
      .def(
          "process",
          [](const ards::DeflectionDetector& d, const py::handle& left, const py::handle& right,
             bool with_masks) {
            auto l = view_of<uint8_t>(left, {3}, "left");
            auto r = view_of<uint8_t>(right, {3}, "right");
            py::gil_scoped_release nogil;
            return d.process(l.mat, r.mat, with_masks);
          },
          py::arg("left"), py::arg("right"), py::arg("with_masks") = false)
      .def_property_readonly("crop", [](const ards::DeflectionDetector& d) { return rect_tuple(d.crop()); })
      .def_property_readonly("path_centre_px",
                             [](const ards::DeflectionDetector& d) {
                               return py::make_tuple(d.path_centre_px().x, d.path_centre_px().y);
                             })
      .def_property_readonly("path_radius_px", &ards::DeflectionDetector::path_radius_px)
      .def_property_readonly("px_per_mm", &ards::DeflectionDetector::px_per_mm)
      .def_property_readonly("rectification", &ards::DeflectionDetector::rectification,
                             py::return_value_policy::reference_internal)
      .def_property_readonly("baseline_depth",
                             [](const ards::DeflectionDetector& d) { return to_numpy(d.baseline_depth()); })
      .def(
          "shell_mask",
          [](const ards::DeflectionDetector& d, const py::handle& img) {
            auto v = view_of<uint8_t>(img, {3}, "image");
            cv::Mat mask;
            {
              py::gil_scoped_release nogil;
              mask = d.shell_mask(v.mat);
            }
            return to_numpy(mask);
          },
          py::arg("image"));

  // Test hooks for the numpy <-> cv::Mat header (tests/test_vision_ndarray.py).
  m.def(
      "_view_info",
      [](const py::handle& a) {
        auto v = view_of<uint8_t>(a, {1, 3, 4}, "array");
        return py::dict(py::arg("copied") = v.copied,
                        py::arg("data") = reinterpret_cast<std::uintptr_t>(v.mat.data),
                        py::arg("rows") = v.mat.rows, py::arg("cols") = v.mat.cols,
                        py::arg("channels") = v.mat.channels(), py::arg("step") = v.mat.step[0],
                        py::arg("sum") = cv::sum(v.mat)[0]);
      },
      py::arg("array"));
  m.def(
      "_float_view_info",
      [](const py::handle& a) {
        auto v = view_of<float>(a, {1}, "array");
        return py::dict(py::arg("copied") = v.copied,
                        py::arg("data") = reinterpret_cast<std::uintptr_t>(v.mat.data),
                        py::arg("sum") = cv::sum(v.mat)[0]);
      },
      py::arg("array"));
  m.def(
      "_make_mat",
      [](int rows, int cols, int channels, const std::string& dtype) {
        const int depth = dtype == "uint8"     ? CV_8U
                          : dtype == "float32" ? CV_32F
                          : dtype == "int32"   ? CV_32S
                                               : -1;
        if (depth < 0) throw py::value_error("dtype must be uint8, float32 or int32");
        cv::Mat m(rows, cols, CV_MAKETYPE(depth, channels));
        // Element i (row-major, channel-interleaved) holds i modulo 251, so the layout is checkable.
        cv::Mat flat = m.reshape(1, 1);
        for (int i = 0; i < static_cast<int>(flat.total()); ++i) {
          if (depth == CV_8U) flat.at<uint8_t>(i) = static_cast<uint8_t>(i % 251);
          if (depth == CV_32F) flat.at<float>(i) = static_cast<float>(i % 251);
          if (depth == CV_32S) flat.at<int32_t>(i) = i % 251;
        }
        return to_numpy(m);
      },
      py::arg("rows"), py::arg("cols"), py::arg("channels"), py::arg("dtype"));
}
