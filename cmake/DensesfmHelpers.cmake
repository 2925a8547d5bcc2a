# Helpers that give every stage library and test the same flags and layout.

set(DENSESFM_WARNING_FLAGS -Wall -Wextra -Wpedantic -Wnon-virtual-dtor -Woverloaded-virtual)
if(DENSESFM_WERROR)
  list(APPEND DENSESFM_WARNING_FLAGS -Werror)
endif()
# The stages parallelise with their own OpenMP loops. Eigen built with OpenMP
# would also start a team for every larger matrix product whenever the caller
# runs in a one-thread team (--threads 1), which spun 60 % of the time in
# libgomp and made track refinement 100x slower.
add_compile_definitions(EIGEN_DONT_PARALLELIZE)
if(DENSESFM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

# Precompiled headers: every translation unit parses the standard library,
# Eigen and OpenCV's core (and the tests GoogleTest), a third of its compile
# time. Two host targets compile them once; every library, test and the CLI
# reuse theirs. GCC uses a precompiled header only under the same predefined
# macros, hence -fopenmp and the warning flags on every target; sources with other target options
# (the AVX2 kernels) and targets with LibTorch's ABI macro opt out. Off for
# clang (the fuzz build), which rejects rather than ignores a mismatch.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set(DENSESFM_PCH_DEFAULT ON)
else()
  set(DENSESFM_PCH_DEFAULT OFF)
endif()
option(DENSESFM_PRECOMPILED_HEADERS "Precompile the common headers (GCC)" ${DENSESFM_PCH_DEFAULT})
set(DENSESFM_PCH_HEADERS <algorithm> <array> <cmath> <cstdint> <filesystem> <functional> <map>
    <memory> <mutex> <optional> <set> <sstream> <string> <unordered_map> <utility> <vector>
    <Eigen/Core> <Eigen/Geometry> <opencv2/core.hpp>)

# densesfm_add_pch_hosts(): call once the packages are found.
function(densesfm_add_pch_hosts)
  if(NOT DENSESFM_PRECOMPILED_HEADERS)
    return()
  endif()
  set(host_source ${PROJECT_SOURCE_DIR}/cmake/pch_host.cc)
  add_library(densesfm_pch_lib OBJECT ${host_source})
  target_link_libraries(densesfm_pch_lib PRIVATE Eigen3::Eigen opencv_core OpenMP::OpenMP_CXX)
  # -Wpedantic changes the predefined macros, so the warnings match too.
  target_compile_options(densesfm_pch_lib PRIVATE ${DENSESFM_WARNING_FLAGS})
  target_precompile_headers(densesfm_pch_lib PRIVATE ${DENSESFM_PCH_HEADERS})
  if(DENSESFM_BUILD_TESTS)
    add_library(densesfm_pch_test OBJECT ${host_source})
    target_link_libraries(densesfm_pch_test PRIVATE Eigen3::Eigen opencv_core OpenMP::OpenMP_CXX
                          GTest::gtest)
    target_compile_options(densesfm_pch_test PRIVATE ${DENSESFM_WARNING_FLAGS})
    target_precompile_headers(densesfm_pch_test PRIVATE ${DENSESFM_PCH_HEADERS} <gtest/gtest.h>)
  endif()
endfunction()

# densesfm_reuse_pch(target host)
function(densesfm_reuse_pch target host)
  target_link_libraries(${target} PRIVATE OpenMP::OpenMP_CXX)
  if(DENSESFM_PRECOMPILED_HEADERS)
    target_precompile_headers(${target} REUSE_FROM ${host})
  endif()
endfunction()

# densesfm_add_library(NAME name SRCS ... PUBLIC_DEPS ... PRIVATE_DEPS ...)
function(densesfm_add_library)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(${ARG_NAME} STATIC ${ARG_SRCS})
  target_include_directories(${ARG_NAME} PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_compile_options(${ARG_NAME} PRIVATE ${DENSESFM_WARNING_FLAGS})
  target_link_libraries(${ARG_NAME} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  densesfm_reuse_pch(${ARG_NAME} densesfm_pch_lib)
endfunction()

# densesfm_add_test(NAME name SRCS ... DEPS ...): one GoogleTest binary, tests
# discovered into CTest with the binary name as prefix ("io_test.ColmapText...").
function(densesfm_add_test)
  if(NOT DENSESFM_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "" "NAME" "SRCS;DEPS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SRCS})
  target_compile_options(${ARG_NAME} PRIVATE ${DENSESFM_WARNING_FLAGS})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_DEPS} densesfm_testing GTest::gtest_main)
  densesfm_reuse_pch(${ARG_NAME} densesfm_pch_test)
  gtest_discover_tests(${ARG_NAME} DISCOVERY_TIMEOUT 60 TEST_PREFIX "${ARG_NAME}."
    PROPERTIES ENVIRONMENT "DENSESFM_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endfunction()
