cmake_minimum_required(VERSION 3.25)
# C: the rig protocol's codec (hardware/protocol) is C99, shared with the AVR firmware.
project(maglev-lab VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(MAGLEV_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(MAGLEV_WERROR "Treat warnings as errors" ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

# Warnings for every target of the project (not for system headers).
add_library(maglev_warnings INTERFACE)
target_compile_options(maglev_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
  -Wnon-virtual-dtor -Wold-style-cast -Woverloaded-virtual -Wimplicit-fallthrough
  # GCC 12 at -O3 reports impossible overlaps in std::string concatenation (GCC bug 105651)
  $<$<CXX_COMPILER_ID:GNU>:-Wno-restrict>
  # and, with the sanitizers' instrumentation, uninitialized reads inside std::regex/std::function
  $<$<AND:$<CXX_COMPILER_ID:GNU>,$<BOOL:${MAGLEV_SANITIZE}>>:-Wno-maybe-uninitialized>
  $<$<BOOL:${MAGLEV_WERROR}>:-Werror>)

if(MAGLEV_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# The fuzz tree (./lab test's build/fuzz): clang, every object with libFuzzer's coverage and
# the address and undefined-behaviour sanitizers; only the libraries and fuzz/ (see below).
option(MAGLEV_FUZZ "Build the libFuzzer targets of fuzz/ and the libraries they need (clang)" OFF)
if(MAGLEV_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang" OR NOT CMAKE_C_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "MAGLEV_FUZZ needs clang for C and C++ (libFuzzer): CC=clang-14 CXX=clang++-14")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.11 REQUIRED)

set(MAGLEV_VERSION "${PROJECT_VERSION}")

add_subdirectory(control)
add_subdirectory(control/config)
add_subdirectory(sim)
add_subdirectory(hardware)
add_subdirectory(grading)
add_subdirectory(server)

if(MAGLEV_FUZZ)
  enable_testing()
  add_subdirectory(fuzz)
  return()
endif()

# The tests' and benchmarks' paths to the source tree and the built programs (tests/support).
add_subdirectory(tests/support)

option(MAGLEV_BENCH "Build the benchmarks of bench/" ON)
if(MAGLEV_BENCH)
  add_subdirectory(bench)
endif()

include(CTest)
if(BUILD_TESTING)
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()
