cmake_minimum_required(VERSION 3.22)
project(densesfm VERSION 0.2.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DENSESFM_WERROR "Treat compiler warnings as errors" ON)
option(DENSESFM_WITH_TORCH "Build the LibTorch plug-ins (learned matchers)" OFF)
option(DENSESFM_BUILD_TESTS "Build the unit tests" ON)
option(DENSESFM_BUILD_BENCHMARKS "Build the Google Benchmark programs" OFF)
option(DENSESFM_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(DENSESFM_FUZZ "Build the libFuzzer targets in fuzz/ (clang only)" OFF)
# Unity builds compile each target's sources in batches of eight as one
# translation unit: a fresh build parses the shared headers an eighth as often
# (a fresh build of everything with the LibTorch plug-ins: 485 -> 289 s on 2
# cores). Turn off for quicker rebuilds after editing one file.
option(DENSESFM_UNITY_BUILD "Compile each target's sources in batches" ON)
set(CMAKE_UNITY_BUILD ${DENSESFM_UNITY_BUILD})

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(DensesfmHelpers)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d ximgproc)
find_package(SQLite3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(nanoflann REQUIRED)
# Header-only; exact point-to-mesh distances for evaluation.
set(CGAL_DO_NOT_WARN_ABOUT_CMAKE_BUILD_TYPE TRUE)
find_package(CGAL REQUIRED)
find_package(OpenMP REQUIRED)
find_package(Threads REQUIRED)
# Exiv2 reads the photos' EXIF focal lengths (Debian's CMake package file
# adds a compile definition that would disable the precompiled headers).
find_package(PkgConfig REQUIRED)
pkg_check_modules(EXIV2 REQUIRED IMPORTED_TARGET exiv2)
if(DENSESFM_WITH_TORCH)
  find_package(Torch REQUIRED)
endif()
if(DENSESFM_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
endif()

if(DENSESFM_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()
densesfm_add_pch_hosts()

add_subdirectory(src/densesfm)
if(DENSESFM_FUZZ)
  add_subdirectory(fuzz)
endif()
