densesfm_add_library(NAME densesfm_sfm
  SRCS track_builder.cc triangulation.cc
  PUBLIC_DEPS densesfm_scene)

densesfm_add_test(NAME sfm_test
  SRCS track_builder_test.cc triangulation_test.cc
  DEPS densesfm_sfm)
