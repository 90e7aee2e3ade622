// pybind11 module ards._host: the C++ vision core for Python.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "ards/build_info.hpp"

namespace py = pybind11;

PYBIND11_MODULE(_host, m) {
  m.doc() = "ARDS C++ vision core (stereo depth, deflection detector)";
  m.def("build_info", &ards::build_info, "Library versions this module was built against.");
}
