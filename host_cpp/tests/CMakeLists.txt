# GoogleTest for the vision core, registered with ctest (only when ARDS_BUILD_TESTS is ON).
include(GoogleTest)
add_executable(test_host_vision test_calibration.cpp test_stereo.cpp test_deflection.cpp)
target_link_libraries(test_host_vision PRIVATE ards_host GTest::gtest_main)
target_compile_options(test_host_vision PRIVATE ${ARDS_WARNING_FLAGS})
gtest_discover_tests(test_host_vision TEST_PREFIX "host_vision." DISCOVERY_TIMEOUT 30)
