densesfm_add_library(NAME densesfm_refinement
  SRCS feature_map.cc gp_solve.cc kernel_matcher.cc track_refinement.cc refinement_loop.cc
       photometric_polish.cc ray_refinement.cc track_shards.cc sharded_refinement.cc
  PUBLIC_DEPS densesfm_scene densesfm_ba densesfm_sfm densesfm_matching Eigen3::Eigen ${OpenCV_LIBS}
  PRIVATE_DEPS densesfm_io OpenMP::OpenMP_CXX nanoflann::nanoflann)
# The GP solve (three quarters of the matcher's time) also gets an AVX2/FMA
# build, chosen at run time; see gp_solve.h.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  target_sources(densesfm_refinement PRIVATE gp_solve_avx2.cc)
  set_source_files_properties(gp_solve_avx2.cc PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma"
    SKIP_PRECOMPILE_HEADERS ON)
  set_source_files_properties(gp_solve.cc PROPERTIES COMPILE_DEFINITIONS DENSESFM_GP_AVX2)
endif()

densesfm_add_test(NAME refinement_test
  SRCS feature_map_test.cc gp_solve_test.cc kernel_matcher_test.cc track_refinement_test.cc refinement_loop_test.cc
       photometric_polish_test.cc ray_refinement_test.cc track_shards_test.cc
  DEPS densesfm_refinement densesfm_synth OpenMP::OpenMP_CXX)

if(DENSESFM_BUILD_BENCHMARKS)
  add_executable(gp_solve_bench ${PROJECT_SOURCE_DIR}/bench/gp_solve_bench.cc)
  target_compile_options(gp_solve_bench PRIVATE ${DENSESFM_WARNING_FLAGS})
  target_link_libraries(gp_solve_bench PRIVATE densesfm_refinement benchmark::benchmark)
endif()
