densesfm_add_library(NAME densesfm_synth
  SRCS placeholder.cc
  PUBLIC_DEPS densesfm_scene)
