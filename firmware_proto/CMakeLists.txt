# firmware_proto: the sensor-node protocol. A portable C99 library (encode/decode every frame,
# the reference node logic behind a HAL) with no dependencies, so it builds in every profile
# (also the Raspberry Pi one). The shared build of it is installed as the Python package
# `ards_fw`, which sim_devices.devices.can_node loads to run the node logic in the emulated CAN node.

set(ARDS_FW_SOURCES src/proto.c src/node.c)

add_library(ards_fw STATIC ${ARDS_FW_SOURCES})
target_include_directories(ards_fw PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include")
target_compile_options(ards_fw PRIVATE ${ARDS_WARNING_FLAGS})
set_target_properties(ards_fw PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)

add_library(ards_fw_shared SHARED ${ARDS_FW_SOURCES})
target_include_directories(ards_fw_shared PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/include")
target_compile_options(ards_fw_shared PRIVATE ${ARDS_WARNING_FLAGS})
set_target_properties(ards_fw_shared PROPERTIES OUTPUT_NAME ards_fw C_STANDARD 99 C_STANDARD_REQUIRED ON
                                                C_EXTENSIONS OFF)

# PROTO_VERSION is read from the C header, its one source (ards.proto takes it from here).
file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/include/ards_fw/proto.h" _version_line
     REGEX "^#define ARDS_PROTO_VERSION [0-9]+u?$")
string(REGEX REPLACE "^#define ARDS_PROTO_VERSION ([0-9]+)u?$" "\\1" ARDS_PROTO_VERSION "${_version_line}")
if(NOT ARDS_PROTO_VERSION MATCHES "^[0-9]+$")
  message(FATAL_ERROR "firmware_proto/include/ards_fw/proto.h: no '#define ARDS_PROTO_VERSION <n>u' line")
endif()
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS include/ards_fw/proto.h)

# The Python package ards_fw: the shared library and a locator. A CMake-only top-level package,
# because the editable (redirect) install resolves sim_devices/ to the source tree.
set(_fw_py "${CMAKE_CURRENT_BINARY_DIR}/py/ards_fw")
file(WRITE "${_fw_py}/__init__.py"
"\"\"\"The firmware_proto C library (libards_fw), built by CMake; loaded with ctypes.\"\"\"

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Final

# From firmware_proto/include/ards_fw/proto.h (ARDS_PROTO_VERSION), at build time.
PROTO_VERSION: Final = ${ARDS_PROTO_VERSION}


def library_path() -> Path:
    \"\"\"Path of the shared library libards_fw installed with this package.\"\"\"
    return Path(str(resources.files(__name__).joinpath(\"libards_fw.so\")))
")
file(WRITE "${_fw_py}/py.typed" "")
install(FILES "${_fw_py}/__init__.py" "${_fw_py}/py.typed" DESTINATION "${ARDS_PY_INSTALL_DIR}/ards_fw")
install(TARGETS ards_fw_shared LIBRARY DESTINATION "${ARDS_PY_INSTALL_DIR}/ards_fw")

if(ARDS_BUILD_TESTS)
  include(GoogleTest)
  foreach(_t test_vectors test_node)
    add_executable(fw_${_t} tests/${_t}.cpp)
    target_link_libraries(fw_${_t} PRIVATE ards_fw GTest::gtest_main)
    target_compile_options(fw_${_t} PRIVATE ${ARDS_WARNING_FLAGS})
    target_compile_definitions(fw_${_t} PRIVATE ARDS_VECTORS_FILE="${CMAKE_CURRENT_SOURCE_DIR}/vectors/frames.txt")
    gtest_discover_tests(fw_${_t} TEST_PREFIX "firmware_proto.")
  endforeach()

  # The fuzz target needs clang's libFuzzer; the main build may use another compiler, so clang is
  # called directly. scripts/setup.sh installs clang and libclang-rt-14-dev.
  find_program(ARDS_CLANG NAMES clang clang-16 clang-15 clang-14)
  if(ARDS_CLANG)
    set(_fuzz "${CMAKE_CURRENT_BINARY_DIR}/fuzz_decode")
    set(_fuzz_src "${CMAKE_CURRENT_SOURCE_DIR}/fuzz/fuzz_decode.c")
    add_custom_command(
      OUTPUT "${_fuzz}"
      COMMAND "${ARDS_CLANG}" -std=c99 -g -O1 -Wall -Wextra -Werror -fsanitize=fuzzer,address,undefined
              -fno-sanitize-recover=undefined -I "${CMAKE_CURRENT_SOURCE_DIR}/include" "${_fuzz_src}"
              "${CMAKE_CURRENT_SOURCE_DIR}/src/proto.c" -o "${_fuzz}"
      DEPENDS "${_fuzz_src}" src/proto.c include/ards_fw/proto.h
      COMMENT "clang libFuzzer: fuzz_decode"
      VERBATIM)
    add_custom_target(fw_fuzz_decode ALL DEPENDS "${_fuzz}")
    set(_corpus "${CMAKE_CURRENT_BINARY_DIR}/fuzz_corpus")
    file(MAKE_DIRECTORY "${_corpus}")
    # A few seconds of fuzzing in every ctest run; the corpus grows in the build tree.
    add_test(NAME firmware_proto.fuzz_decode
             COMMAND "${_fuzz}" -max_total_time=4 -seed=1 -rss_limit_mb=1024 "${_corpus}")
  else()
    # The issue asks for the fuzz target in the test suite: a build with tests and without it
    # would pass with a test missing, so it is refused.
    message(FATAL_ERROR "firmware_proto: ARDS_BUILD_TESTS needs clang for the libFuzzer target "
                        "(apt-get install clang libclang-rt-14-dev, as scripts/setup.sh does)")
  endif()
endif()
