densesfm_add_library(NAME densesfm_pipeline
  SRCS image_list.cc camera_setup.cc
  PUBLIC_DEPS densesfm_scene
  PRIVATE_DEPS ${OpenCV_LIBS})

densesfm_add_test(NAME pipeline_test
  SRCS image_list_test.cc
  DEPS densesfm_pipeline ${OpenCV_LIBS})
