# Generates the LCM bindings (C++ headers and the Python package ards_msgs) at build time with the
# lcm-gen of the lcm wheel, and a C++ header of the channel registry from channels.csv.
# Generated code lives only in the build tree; it is never committed.

# Every message type, listed by hand so that a new .lcm file is a deliberate change.
set(ARDS_LCM_TYPES
  arm_command_t
  arm_state_t
  completion_t
  deflection_t
  force_sample_t
  sampler_command_t
  sampler_status_t
  signed_t
  supervisor_command_t
  trajectory_t
  vision_command_t
  workflow_state_t
)

file(GLOB _lcm_files RELATIVE "${CMAKE_CURRENT_SOURCE_DIR}" CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.lcm")
foreach(_f IN LISTS _lcm_files)
  get_filename_component(_t "${_f}" NAME_WE)
  if(NOT _t IN_LIST ARDS_LCM_TYPES)
    message(FATAL_ERROR "lcm_types/${_f} is not listed in ARDS_LCM_TYPES (lcm_types/CMakeLists.txt); add it there.")
  endif()
endforeach()

set(_gen "${CMAKE_CURRENT_BINARY_DIR}/gen")
set(_lcm_sources "")
set(_cpp_headers "")
set(_py_files "${_gen}/py/ards_msgs/__init__.py")
foreach(_t IN LISTS ARDS_LCM_TYPES)
  if(NOT EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/${_t}.lcm")
    message(FATAL_ERROR "ARDS_LCM_TYPES lists ${_t} but lcm_types/${_t}.lcm does not exist.")
  endif()
  list(APPEND _lcm_sources "${CMAKE_CURRENT_SOURCE_DIR}/${_t}.lcm")
  list(APPEND _cpp_headers "${_gen}/cpp/ards_msgs/${_t}.hpp")
  list(APPEND _py_files "${_gen}/py/ards_msgs/${_t}.py")
endforeach()

# Beside lcm-gen's output, gen_python.py writes the Python stubs (*.pyi), the constants as enums
# (ards_msgs.enums) and the channel registry of channels.csv for Python (ards_msgs.channels) and
# C++ (channels.hpp): the one reader of channels.csv.
set(_registry_outputs "${_gen}/cpp/ards_msgs/channels.hpp" "${_gen}/py/ards_msgs/channels.py"
    "${_gen}/py/ards_msgs/enums.py" "${_gen}/py/ards_msgs/__init__.pyi" "${_gen}/py/ards_msgs/py.typed")
foreach(_t IN LISTS ARDS_LCM_TYPES)
  list(APPEND _registry_outputs "${_gen}/py/ards_msgs/${_t}.pyi")
endforeach()
set(_gen_python "${CMAKE_CURRENT_SOURCE_DIR}/gen_python.py")

add_custom_command(
  OUTPUT ${_cpp_headers} ${_py_files} ${_registry_outputs}
  COMMAND "${CMAKE_COMMAND}" -E rm -rf "${_gen}/py/ards_msgs/__pycache__"
  COMMAND lcm-gen -x --cpp-hpath "${_gen}/cpp" -p --ppath "${_gen}/py" ${_lcm_sources}
  COMMAND "${Python3_EXECUTABLE}" "${_gen_python}" --package-dir "${_gen}/py/ards_msgs"
          --channels "${CMAKE_CURRENT_SOURCE_DIR}/channels.csv"
          --hpp-template "${CMAKE_CURRENT_SOURCE_DIR}/channels.hpp.in"
          --hpp-out "${_gen}/cpp/ards_msgs/channels.hpp"
  DEPENDS ${_lcm_sources} "${_gen_python}" channels.csv channels.hpp.in
  COMMENT "lcm-gen and gen_python.py: ards_msgs (C++ and Python, stubs, enums, channel registry)"
  VERBATIM)
add_custom_target(ards_msgs_gen ALL DEPENDS ${_cpp_headers} ${_py_files} ${_registry_outputs})

add_library(ards_msgs INTERFACE)
add_dependencies(ards_msgs ards_msgs_gen)
target_include_directories(ards_msgs INTERFACE "${_gen}/cpp")
target_link_libraries(ards_msgs INTERFACE lcm-coretypes)

install(DIRECTORY "${_gen}/py/ards_msgs" DESTINATION "${ARDS_PY_INSTALL_DIR}"
        PATTERN "__pycache__" EXCLUDE)

# Java classes of the types in a jar, so that lcm-spy (`ards spy`) decodes every ARDS channel.
# Built only where a JDK is found (AUTO); ON requires one, OFF skips it. Installed beside the
# Python package, where `ards spy` finds it.
set(ARDS_LCM_JAVA AUTO CACHE STRING "Build ards_msgs.jar for lcm-spy: AUTO (when a JDK is found), ON or OFF")
if(NOT ARDS_LCM_JAVA STREQUAL "OFF")
  if(ARDS_LCM_JAVA STREQUAL "ON")
    find_package(Java 1.8 REQUIRED COMPONENTS Development)
  else()
    find_package(Java 1.8 COMPONENTS Development)
  endif()
  set(_lcm_jar "${ARDS_LCM_PREFIX}/share/java/lcm.jar")
  if(Java_FOUND AND NOT EXISTS "${_lcm_jar}")
    message(WARNING "the lcm wheel has no ${_lcm_jar}: ards_msgs.jar is not built")
  elseif(Java_FOUND)
    include(UseJava)
    set(_java_sources "")
    foreach(_t IN LISTS ARDS_LCM_TYPES)
      list(APPEND _java_sources "${_gen}/java/ards_msgs/${_t}.java")
    endforeach()
    add_custom_command(
      OUTPUT ${_java_sources}
      COMMAND lcm-gen -j --jpath "${_gen}/java" ${_lcm_sources}
      DEPENDS ${_lcm_sources}
      COMMENT "lcm-gen: ards_msgs (Java, for lcm-spy)"
      VERBATIM)
    add_jar(ards_msgs_java SOURCES ${_java_sources} INCLUDE_JARS "${_lcm_jar}" OUTPUT_NAME ards_msgs)
    get_target_property(_jar ards_msgs_java JAR_FILE)
    install(FILES "${_jar}" DESTINATION "${ARDS_PY_INSTALL_DIR}/ards_msgs")
    message(STATUS "ards_msgs.jar (lcm-spy) will be built with ${Java_JAVAC_EXECUTABLE}")
  else()
    message(STATUS "no JDK found: ards_msgs.jar (lcm-spy) is not built (ARDS_LCM_JAVA=${ARDS_LCM_JAVA})")
  endif()
endif()
