densesfm_add_library(NAME densesfm_matching
  SRCS matching_options.cc sparse_geometry.cc epipm.cc sampling.cc match_store.cc
       image_loader.cc match_images.cc
  PUBLIC_DEPS densesfm_scene ${OpenCV_LIBS}
  PRIVATE_DEPS OpenMP::OpenMP_CXX)

densesfm_add_test(NAME matching_test
  SRCS test_scenes.cc epipm_test.cc sampling_test.cc match_store_test.cc match_images_test.cc
  DEPS densesfm_matching)

if(DENSESFM_BUILD_BENCHMARKS)
  add_executable(match_pair ${PROJECT_SOURCE_DIR}/bench/match_pair.cc)
  target_compile_options(match_pair PRIVATE ${DENSESFM_WARNING_FLAGS})
  target_link_libraries(match_pair PRIVATE densesfm_matching)
endif()
