# host_cpp: the C++17 vision core (OpenCV, Eigen) and its pybind11 module ards._host.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc calib3d)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(pybind11 CONFIG REQUIRED)

add_library(ards_host STATIC
  src/build_info.cpp
  src/calibration.cpp
  src/stereo.cpp
  src/deflection.cpp
)
target_include_directories(ards_host PUBLIC include)
target_link_libraries(ards_host PUBLIC ${OpenCV_LIBS} Eigen3::Eigen)
target_compile_options(ards_host PRIVATE ${ARDS_WARNING_FLAGS})

pybind11_add_module(_host python/module.cpp)
target_link_libraries(_host PRIVATE ards_host)
target_compile_options(_host PRIVATE ${ARDS_WARNING_FLAGS})
install(TARGETS _host LIBRARY DESTINATION "${ARDS_PY_INSTALL_DIR}/ards")

if(ARDS_BUILD_TESTS)
  add_subdirectory(tests)
endif()
