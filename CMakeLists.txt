cmake_minimum_required(VERSION 3.20)
project(ards VERSION 0.1.0 LANGUAGES C CXX)

# ARDS: one CMake build for the LCM bindings, the sensor-node protocol library, the C++ vision
# core and its pybind11 module. scikit-build-core drives it for `pip install`; `make test` also
# builds the C++ tests in the same tree and runs them with ctest.

option(ARDS_WITH_HOST_CPP "Build host_cpp (OpenCV, Eigen) and the ards._host module; OFF for the Raspberry Pi" ON)
option(ARDS_BUILD_TESTS "Build the C++ tests (GoogleTest) and register them with ctest" OFF)
option(ARDS_WARNINGS_AS_ERRORS "Treat compiler warnings as errors" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

# Warnings for our own targets only (generated and third-party code is not ours to fix).
set(ARDS_WARNING_FLAGS -Wall -Wextra -Wpedantic)
if(ARDS_WARNINGS_AS_ERRORS)
  list(APPEND ARDS_WARNING_FLAGS -Werror)
endif()

find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)

# The PyPI lcm wheel ships lcm-gen, the headers, liblcm and its CMake config inside site-packages.
execute_process(
  COMMAND "${Python3_EXECUTABLE}" -c "import lcm, pathlib; print(pathlib.Path(lcm.__file__).resolve().parent.parent)"
  OUTPUT_VARIABLE ARDS_LCM_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _lcm_rc)
if(NOT _lcm_rc EQUAL 0)
  message(FATAL_ERROR "The Python package 'lcm' is not importable by ${Python3_EXECUTABLE}; "
                      "install it (pip install lcm) before building ARDS.")
endif()
find_package(lcm CONFIG REQUIRED PATHS "${ARDS_LCM_PREFIX}/lib/lcm/cmake" NO_DEFAULT_PATH)

if(SKBUILD)
  set(ARDS_PY_INSTALL_DIR ".")          # wheel root = site-packages
else()
  set(ARDS_PY_INSTALL_DIR "python")
endif()

if(ARDS_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
endif()

add_subdirectory(lcm_types)
add_subdirectory(firmware_proto)
if(ARDS_WITH_HOST_CPP)
  add_subdirectory(host_cpp)
endif()
if(ARDS_BUILD_TESTS)
  add_subdirectory(tests/cpp)
endif()
