densesfm_add_library(NAME densesfm_gt
  SRCS placeholder.cc
  PUBLIC_DEPS densesfm_scene)
