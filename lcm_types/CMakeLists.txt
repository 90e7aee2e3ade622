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

# The registry must name only listed types.
file(STRINGS "${CMAKE_CURRENT_SOURCE_DIR}/channels.csv" _rows REGEX "^[A-Z]")
set(_entries "")
foreach(_row IN LISTS _rows)
  string(REPLACE "," ";" _cols "${_row}")
  list(LENGTH _cols _n)
  if(NOT _n EQUAL 5)
    message(FATAL_ERROR "lcm_types/channels.csv: row '${_row}' needs 5 columns: channel,type,rate_hz,logged,auth")
  endif()
  list(GET _cols 0 _ch)
  list(GET _cols 1 _ty)
  list(GET _cols 2 _rate)
  list(GET _cols 3 _logged)
  list(GET _cols 4 _auth)
  if(NOT _ty IN_LIST ARDS_LCM_TYPES)
    message(FATAL_ERROR "lcm_types/channels.csv: channel ${_ch} names type '${_ty}', which is not an lcm type here.")
  endif()
  if(_logged)
    set(_logged_cpp true)
  else()
    set(_logged_cpp false)
  endif()
  if(_auth)
    set(_auth_cpp true)
  else()
    set(_auth_cpp false)
  endif()
  string(APPEND _entries "    ChannelInfo{\"${_ch}\", \"${_ty}\", ${_rate}, ${_logged_cpp}, ${_auth_cpp}},\n")
endforeach()
set(ARDS_CHANNEL_ENTRIES "${_entries}")
configure_file(channels.hpp.in "${_gen}/cpp/ards_msgs/channels.hpp" @ONLY)
configure_file(channels.csv "${_gen}/py/ards_msgs/channels.csv" COPYONLY)

add_custom_command(
  OUTPUT ${_cpp_headers} ${_py_files}
  COMMAND "${CMAKE_COMMAND}" -E rm -rf "${_gen}/py/ards_msgs/__pycache__"
  COMMAND lcm-gen -x --cpp-hpath "${_gen}/cpp" -p --ppath "${_gen}/py" ${_lcm_sources}
  DEPENDS ${_lcm_sources}
  COMMENT "lcm-gen: ards_msgs (C++ and Python)"
  VERBATIM)
add_custom_target(ards_msgs_gen ALL DEPENDS ${_cpp_headers} ${_py_files})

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
