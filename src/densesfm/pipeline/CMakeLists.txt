densesfm_add_library(NAME densesfm_pipeline
  SRCS image_list.cc camera_setup.cc initial_sfm.cc
  PUBLIC_DEPS densesfm_scene densesfm_matching densesfm_mapping densesfm_sfm densesfm_ba
  PRIVATE_DEPS ${OpenCV_LIBS})

densesfm_add_test(NAME pipeline_test
  SRCS image_list_test.cc
  DEPS densesfm_pipeline ${OpenCV_LIBS})

# Separate binary: it renders scenes and runs COLMAP (seconds, not milliseconds).
densesfm_add_test(NAME initial_sfm_test
  SRCS initial_sfm_test.cc
  DEPS densesfm_pipeline densesfm_synth densesfm_io densesfm_eval)
