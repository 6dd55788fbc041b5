cmake_minimum_required(VERSION 3.22)
project(m23 VERSION 0.1.0 LANGUAGES CXX)

# m23: Motion-2-to-3 in C++ (see README.md). Layers, bottom up: tensor -> nn, geometry -> diffusion -> apps.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(M23_WERROR "Treat warnings as errors" OFF)
option(M23_NATIVE "Tune generic code for this CPU (-march=native); the GEMM kernels dispatch at run time either way" ON)
# The target of the generic (not run-time dispatched) code when it is not this CPU, e.g.
# x86-64-v3 (AVX2 + FMA: the `avx2` preset, which builds on an AVX-512 machine what a CPU without
# AVX-512 runs). Overrides M23_NATIVE.
set(M23_MARCH "" CACHE STRING "-march for the generic code (empty: -march=native if M23_NATIVE)")
option(M23_SANITIZE "Build with -fsanitize=address,undefined" OFF)
option(M23_BUILD_TESTS "Build the doctest suite" ON)
option(M23_BUILD_BENCHMARKS "Build the Google Benchmark binaries" ON)
option(M23_BUILD_APPS "Build the command-line tools (m23-bench, m23-data, ...)" ON)
option(M23_FUZZ "Build the parsers' libFuzzer harnesses (clang; fuzz/README.md) instead of their replay tests" OFF)
set(M23_MPI "AUTO" CACHE STRING "Data-parallel runs over MPI (dist/dist.h): AUTO (when found), ON (required), OFF")
set_property(CACHE M23_MPI PROPERTY STRINGS AUTO ON OFF)

find_package(OpenMP REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(xtensor REQUIRED)
# PyTorch's zip archives (tensor/io_torch.h). Through pkg-config: Debian 12's libzip CMake package
# names tools (zipcmp) that libzip-dev does not install.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
set(M23_HAVE_MPI OFF)
# MPI's C API from C++ (the MPI-2 C++ bindings are not used).
set(MPI_CXX_SKIP_MPICXX ON)
if(NOT M23_MPI STREQUAL "OFF" AND NOT M23_FUZZ)
  if(M23_MPI STREQUAL "ON")
    find_package(MPI REQUIRED COMPONENTS CXX)
  else()
    find_package(MPI QUIET COMPONENTS CXX)
  endif()
  if(MPI_CXX_FOUND)
    set(M23_HAVE_MPI ON)
  endif()
endif()
message(STATUS "m23: MPI data-parallel runs: ${M23_HAVE_MPI} (M23_MPI=${M23_MPI})")
if(M23_BUILD_TESTS)
  find_package(doctest REQUIRED)
endif()
if(M23_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()

# Compile options shared by every m23 target (not by third-party code).
add_library(m23_options INTERFACE)
target_compile_options(m23_options INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor
                                             -Wcast-align -Wformat=2 -Wimplicit-fallthrough)
if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  # clang reports `omp simd` loops it did not vectorise (under the sanitizers, most): a remark, not a bug.
  # The GCC-only warnings some files silence (-Wmaybe-uninitialized) are unknown to it.
  target_compile_options(m23_options INTERFACE -Wno-pass-failed -Wno-unknown-warning-option)
endif()
if(M23_WERROR)
  target_compile_options(m23_options INTERFACE -Werror)
endif()
if(M23_MARCH)
  target_compile_options(m23_options INTERFACE -march=${M23_MARCH})
elseif(M23_NATIVE)
  target_compile_options(m23_options INTERFACE -march=native)
endif()
if(M23_SANITIZE)
  target_compile_options(m23_options INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer
                                               -fno-sanitize-recover=undefined)
  target_link_options(m23_options INTERFACE -fsanitize=address,undefined)
endif()
if(M23_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "M23_FUZZ needs clang (libFuzzer): cmake --preset fuzz")
  endif()
  # Coverage instrumentation for every m23 library; the harnesses link libFuzzer's main.
  target_compile_options(m23_options INTERFACE -fsanitize=fuzzer-no-link)
endif()
target_include_directories(m23_options INTERFACE ${PROJECT_SOURCE_DIR})

# The small checkpoint trained on the built-in procedural data that ships with the sources:
# m23-sample's default --checkpoint, checked by tests/test_shipped_model.cpp.
# m23-sample's default (trained on Bandai-Namco: CC BY-NC 4.0, non-commercial) and the licence-free
# one trained on the procedural data (models/README.md).
set(M23_SHIPPED_CHECKPOINT "${PROJECT_SOURCE_DIR}/models/m23-small-bandai.safetensors")
set(M23_PROCEDURAL_CHECKPOINT "${PROJECT_SOURCE_DIR}/models/m23-small-procedural.safetensors")

add_subdirectory(tensor)
add_subdirectory(dist)
add_subdirectory(text)
add_subdirectory(nn)
add_subdirectory(geometry)
add_subdirectory(data)
add_subdirectory(render)
add_subdirectory(diffusion)
add_subdirectory(pipeline)
add_subdirectory(eval)
if(M23_BUILD_APPS)
  add_subdirectory(apps)
endif()

if(M23_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
add_subdirectory(fuzz)
if(M23_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
