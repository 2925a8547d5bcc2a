if(DENSESFM_BUILD_TESTS)
  add_library(densesfm_testing STATIC testing.cc)
  target_include_directories(densesfm_testing PUBLIC ${PROJECT_SOURCE_DIR}/src)
  target_compile_definitions(densesfm_testing PRIVATE
    DENSESFM_DEFAULT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_compile_options(densesfm_testing PRIVATE ${DENSESFM_WARNING_FLAGS})
  target_link_libraries(densesfm_testing PUBLIC GTest::gtest densesfm_scene PRIVATE densesfm_mapping)
endif()
