densesfm_add_library(NAME densesfm_scene
  SRCS camera.cc rigid3.cc reconstruction.cc
  PUBLIC_DEPS densesfm_util Eigen3::Eigen
  PRIVATE_DEPS Ceres::ceres)

densesfm_add_test(NAME scene_test
  SRCS camera_test.cc rigid3_test.cc reconstruction_test.cc
  DEPS densesfm_scene Ceres::ceres)
