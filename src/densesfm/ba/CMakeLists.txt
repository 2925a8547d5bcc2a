densesfm_add_library(NAME densesfm_ba
  SRCS bundle_adjustment.cc
  PUBLIC_DEPS densesfm_scene
  PRIVATE_DEPS Ceres::ceres OpenMP::OpenMP_CXX)

densesfm_add_test(NAME ba_test
  SRCS bundle_adjustment_test.cc
  DEPS densesfm_ba)
