densesfm_add_library(NAME densesfm_refinement
  SRCS feature_map.cc kernel_matcher.cc track_refinement.cc refinement_loop.cc
  PUBLIC_DEPS densesfm_scene densesfm_ba densesfm_sfm Eigen3::Eigen ${OpenCV_LIBS}
  PRIVATE_DEPS OpenMP::OpenMP_CXX)

densesfm_add_test(NAME refinement_test
  SRCS feature_map_test.cc kernel_matcher_test.cc track_refinement_test.cc refinement_loop_test.cc
  DEPS densesfm_refinement densesfm_synth OpenMP::OpenMP_CXX)
