densesfm_add_library(NAME densesfm_eval
  SRCS placeholder.cc
  PUBLIC_DEPS densesfm_scene)
