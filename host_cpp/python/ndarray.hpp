#pragma once
// numpy <-> cv::Mat, the one place the two meet.
//
// In:  view_of() wraps a numpy array as a cv::Mat header over the same buffer (no copy) when its
//      layout allows it: positive strides, pixels packed within a row (rows may be padded, as in a
//      crop of a larger array). Any other layout is copied to a C-contiguous array first. The
//      dtype and shape are checked, never converted: a wrong one is a TypeError/ValueError naming
//      the argument.
// Out: to_numpy() hands a cv::Mat's buffer to numpy without a copy; a capsule owns the Mat and
//      frees it when the array dies.
//
// Keep the returned MatView alive (it holds the numpy array) for as long as the Mat is used; it
// may be used with the GIL released, but it must be destroyed with the GIL held.

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <opencv2/core.hpp>

#include <memory>
#include <string>
#include <vector>

namespace ards::pycv {

namespace py = pybind11;

struct MatView {
  cv::Mat mat;
  py::array keep;  // the array the Mat points into (the caller's, or a contiguous copy)
  bool copied = false;
};

template <typename T>
constexpr int cv_depth();
template <>
constexpr int cv_depth<uint8_t>() {
  return CV_8U;
}
template <>
constexpr int cv_depth<float>() {
  return CV_32F;
}
template <>
constexpr int cv_depth<int32_t>() {
  return CV_32S;
}

inline bool packed_rows(const py::array& a) {
  const auto item = static_cast<py::ssize_t>(a.itemsize());
  if (a.ndim() == 2)
    return a.strides(1) == item && a.strides(0) >= a.shape(1) * item && a.strides(0) % item == 0;
  return a.strides(2) == item && a.strides(1) == a.shape(2) * item &&
         a.strides(0) >= a.shape(1) * a.strides(1) && a.strides(0) % item == 0;
}

// `channels`: the accepted channel counts; 1 means a 2-D array (H, W), others (H, W, C).
template <typename T>
MatView view_of(const py::handle& obj, const std::vector<int>& channels, const char* what) {
  if (!py::isinstance<py::array>(obj)) throw py::type_error(std::string(what) + ": expected a numpy array");
  auto a = py::reinterpret_borrow<py::array>(obj);
  if (!a.dtype().is(py::dtype::of<T>()))
    throw py::type_error(std::string(what) + ": expected dtype " + std::string(py::str(py::dtype::of<T>())) +
                         ", got " + std::string(py::str(a.dtype())));
  const int ch = a.ndim() == 2 ? 1 : (a.ndim() == 3 ? static_cast<int>(a.shape(2)) : -1);
  bool ok = false;
  for (int c : channels) ok = ok || c == ch;
  if (!ok || a.ndim() < 2 || (a.ndim() == 3 && ch == 1)) {
    std::string want;
    for (int c : channels)
      want += (want.empty() ? "" : " or ") + (c == 1 ? std::string("HxW") : "HxWx" + std::to_string(c));
    std::string got;
    for (py::ssize_t i = 0; i < a.ndim(); ++i) got += (i ? "x" : "") + std::to_string(a.shape(i));
    throw py::value_error(std::string(what) + ": expected an array of shape " + want + ", got " +
                          (got.empty() ? "a scalar" : got));
  }
  if (a.shape(0) == 0 || a.shape(1) == 0) throw py::value_error(std::string(what) + ": the array is empty");
  MatView v;
  if (!packed_rows(a)) {
    a = py::array_t<T, py::array::c_style>::ensure(a);
    v.copied = true;
  }
  v.keep = a;
  const int type = CV_MAKETYPE(cv_depth<T>(), ch);
  // cv::Mat never writes through a const view here; the cast only satisfies its constructor.
  v.mat = cv::Mat(static_cast<int>(a.shape(0)), static_cast<int>(a.shape(1)), type,
                  const_cast<void*>(a.data()), static_cast<size_t>(a.strides(0)));
  return v;
}

// The Mat's buffer as a numpy array (shape HxW or HxWxC), no copy.
inline py::array to_numpy(cv::Mat m) {
  if (m.empty()) return py::array();
  if (!m.isContinuous()) m = m.clone();
  py::dtype dt;
  switch (m.depth()) {
    case CV_8U:
      dt = py::dtype::of<uint8_t>();
      break;
    case CV_32F:
      dt = py::dtype::of<float>();
      break;
    case CV_32S:
      dt = py::dtype::of<int32_t>();
      break;
    case CV_64F:
      dt = py::dtype::of<double>();
      break;
    default:
      throw std::invalid_argument("to_numpy: unsupported cv::Mat depth");
  }
  const auto esz1 = static_cast<py::ssize_t>(m.elemSize1());
  std::vector<py::ssize_t> shape{m.rows, m.cols};
  std::vector<py::ssize_t> strides{static_cast<py::ssize_t>(m.step[0]),
                                   static_cast<py::ssize_t>(m.elemSize())};
  if (m.channels() > 1) {
    shape.push_back(m.channels());
    strides.push_back(esz1);
  }
  auto owner = std::make_unique<cv::Mat>(std::move(m));
  void* data = owner->data;
  // The capsule takes over the Mat (and so its reference-counted buffer).
  py::capsule base(owner.get(), [](void* p) { delete static_cast<cv::Mat*>(p); });
  owner.release();
  return py::array(dt, shape, strides, data, base);
}

}  // namespace ards::pycv
