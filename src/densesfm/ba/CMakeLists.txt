densesfm_add_library(NAME densesfm_ba
  SRCS bundle_adjustment.cc intrinsics_uncertainty.cc
  PUBLIC_DEPS densesfm_scene
  PRIVATE_DEPS Ceres::ceres OpenMP::OpenMP_CXX)

densesfm_add_test(NAME ba_test
  SRCS bundle_adjustment_test.cc reprojection_cost_test.cc intrinsics_uncertainty_test.cc
  DEPS densesfm_ba Ceres::ceres)

if(DENSESFM_BUILD_BENCHMARKS)
  add_executable(reprojection_cost_bench ${PROJECT_SOURCE_DIR}/bench/reprojection_cost_bench.cc)
  target_compile_options(reprojection_cost_bench PRIVATE ${DENSESFM_WARNING_FLAGS})
  target_link_libraries(reprojection_cost_bench PRIVATE densesfm_scene Ceres::ceres benchmark::benchmark)
endif()
