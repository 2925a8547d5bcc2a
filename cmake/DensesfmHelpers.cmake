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

# densesfm_add_library(NAME name SRCS ... PUBLIC_DEPS ... PRIVATE_DEPS ...)
function(densesfm_add_library)
  cmake_parse_arguments(ARG "" "NAME" "SRCS;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(${ARG_NAME} STATIC ${ARG_SRCS})
  target_include_directories(${ARG_NAME} PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_compile_options(${ARG_NAME} PRIVATE ${DENSESFM_WARNING_FLAGS})
  target_link_libraries(${ARG_NAME} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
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
  gtest_discover_tests(${ARG_NAME} DISCOVERY_TIMEOUT 60 TEST_PREFIX "${ARG_NAME}."
    PROPERTIES ENVIRONMENT "DENSESFM_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endfunction()
