densesfm_add_library(NAME densesfm_sfm
  SRCS track_builder.cc triangulation.cc image_registration.cc
  PUBLIC_DEPS densesfm_scene
  PRIVATE_DEPS ${OpenCV_LIBS})

densesfm_add_test(NAME sfm_test
  SRCS track_builder_test.cc triangulation_test.cc image_registration_test.cc
  DEPS densesfm_sfm)
