# SPDX-License-Identifier: Apache-2.0
# hil/CMakeLists.txt -- the compiled part of the tbmhil wheel (scikit-build-core, hil/pyproject.toml).
#
# Builds from the checkout's firmware/ (beside hil/, or -DTBM_FIRMWARE_DIR=...) what the package
# needs at run time and installs it into the package:
#   tbmhil/_lib/libtbm.so         the C library, float build     (the Makefile's build/host/libtbm.so)
#   tbmhil/_lib/libtbm_double.so  the C library, double build    (build/host-double/libtbm.so)
#   tbmhil/_lib/tbm-agent         the agent daemon, float build   (build/host/bin/tbm-agent)
#   tbmhil/_data/tbm.dbc          the protocol's DBC (generated into firmware/proto/ by tools/gen_dbc.py)
#   tbmhil/_data/tbm_drive.eds    the CiA 402 drives' EDS (firmware/proto/tbm_drive.eds)
#   tbmhil/_data/vcan_up.sh       tools/vcan_up.sh (brings vcan0 up; the VM fallback and `tbm-hil run` as root)
# with the Makefile's host compile-time settings (HOST_DEFS). The Makefile stays the strict build
# (warnings as errors, symbol and call-graph checks); tests/test_wheel.py checks that the two
# builds agree on every compile-time limit.
cmake_minimum_required(VERSION 3.15...3.31)
project(tbmhil_native LANGUAGES C)

set(TBM_FIRMWARE_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../firmware" CACHE PATH "the repository's firmware/ directory")
get_filename_component(TBM_FIRMWARE_DIR "${TBM_FIRMWARE_DIR}" ABSOLUTE)
if(NOT EXISTS "${TBM_FIRMWARE_DIR}/include/tbm/tbm.h")
  message(FATAL_ERROR "tbmhil: no C sources at ${TBM_FIRMWARE_DIR}: build the package from the repository "
                      "checkout (pip install ./hil), not from an sdist or a copy of hil/ alone")
endif()

# The Makefile's HOST_DEFS (both host builds).
set(TBM_HOST_DEFS TBM_MAX_NZ=320)

file(GLOB TBM_LIB_SOURCES CONFIGURE_DEPENDS "${TBM_FIRMWARE_DIR}/src/*.c")
file(GLOB TBM_NODE_SOURCES CONFIGURE_DEPENDS "${TBM_FIRMWARE_DIR}/port/common/*.c")
file(GLOB TBM_PORT_SOURCES CONFIGURE_DEPENDS "${TBM_FIRMWARE_DIR}/port/linux/*.c")
# the daemon and its own units (firmware/app/tbm-agent/: the configuration parser)
file(GLOB TBM_AGENT_UNITS CONFIGURE_DEPENDS "${TBM_FIRMWARE_DIR}/app/tbm-agent/*.c")
set(TBM_AGENT_SOURCE "${TBM_FIRMWARE_DIR}/app/tbm-agent.c" ${TBM_AGENT_UNITS})

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

function(tbm_settings target)
  target_include_directories(${target} PRIVATE "${TBM_FIRMWARE_DIR}/include")
  target_compile_definitions(${target} PRIVATE ${TBM_HOST_DEFS} ${ARGN})
  if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${target} PRIVATE -Wall -Wextra)
  endif()
endfunction()

# float: the library and the objects the agent daemon links
add_library(tbm_float_objects OBJECT ${TBM_LIB_SOURCES})
tbm_settings(tbm_float_objects)
add_library(tbm SHARED $<TARGET_OBJECTS:tbm_float_objects>)
set_target_properties(tbm PROPERTIES OUTPUT_NAME tbm)

# double
add_library(tbm_double SHARED ${TBM_LIB_SOURCES})
tbm_settings(tbm_double TBM_USE_DOUBLE=1)
set_target_properties(tbm_double PROPERTIES OUTPUT_NAME tbm_double)

foreach(lib tbm tbm_double)
  target_link_libraries(${lib} PRIVATE m)
  if(CMAKE_SYSTEM_NAME STREQUAL "Linux")
    target_link_options(${lib} PRIVATE "LINKER:--no-undefined")
  endif()
endforeach()

install(TARGETS tbm tbm_double LIBRARY DESTINATION tbmhil/_lib)
install(FILES "${TBM_FIRMWARE_DIR}/proto/tbm.dbc" "${TBM_FIRMWARE_DIR}/proto/tbm_canopen.dbc"
        "${TBM_FIRMWARE_DIR}/proto/tbm_canopen_fd.dbc" "${TBM_FIRMWARE_DIR}/proto/tbm_drive.eds"
        "${TBM_FIRMWARE_DIR}/../tools/vcan_up.sh" DESTINATION tbmhil/_data)

# The agent daemon needs the Linux SocketCAN port; elsewhere the wheel has the libraries only.
option(TBM_BUILD_AGENT "build the agent daemon tbm-agent (Linux only)" ON)
if(CMAKE_SYSTEM_NAME STREQUAL "Linux" AND TBM_BUILD_AGENT)
  add_executable(tbm-agent ${TBM_AGENT_SOURCE} ${TBM_NODE_SOURCES} ${TBM_PORT_SOURCES}
                 $<TARGET_OBJECTS:tbm_float_objects>)
  tbm_settings(tbm-agent)
  target_link_libraries(tbm-agent PRIVATE m)
  install(TARGETS tbm-agent RUNTIME DESTINATION tbmhil/_lib)
endif()
