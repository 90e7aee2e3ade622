# C++ tests (GoogleTest, registered with ctest) and test programs the Python tests drive.
include(GoogleTest)

# Publishes one of every registered message type, for the cross-language round trip test.
add_executable(ards_lcm_publish_all lcm_publish_all.cpp)
target_link_libraries(ards_lcm_publish_all PRIVATE ards_msgs lcm)
target_compile_options(ards_lcm_publish_all PRIVATE ${ARDS_WARNING_FLAGS})
set_target_properties(ards_lcm_publish_all PROPERTIES BUILD_RPATH "${ARDS_LCM_PREFIX}/lib")

add_executable(test_lcm_types test_lcm_types.cpp)
target_link_libraries(test_lcm_types PRIVATE ards_msgs GTest::gtest_main)
target_compile_options(test_lcm_types PRIVATE ${ARDS_WARNING_FLAGS})
gtest_discover_tests(test_lcm_types)
