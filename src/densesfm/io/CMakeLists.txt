densesfm_add_library(NAME densesfm_io
  SRCS placeholder.cc
  PUBLIC_DEPS densesfm_scene)
