densesfm_add_library(NAME densesfm_splatting
  SRCS gaussians.cc rasterizer.cc raster_avx2.cc loss.cc loss_avx2.cc trainer.cc visibility.cc track_extension.cc
  PUBLIC_DEPS densesfm_scene ${OpenCV_LIBS} OpenMP::OpenMP_CXX
  PRIVATE_DEPS nanoflann::nanoflann)
# Only the kernels get AVX2/FMA; the rest stays portable and dispatches at run time.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|i.86")
  set_source_files_properties(raster_avx2.cc loss_avx2.cc PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma"
    SKIP_PRECOMPILE_HEADERS ON)
endif()

densesfm_add_test(NAME splatting_test
  SRCS rasterizer_test.cc loss_test.cc
  DEPS densesfm_splatting)

# Separate binary: it needs the synthetic scenes.
densesfm_add_test(NAME splatting_scene_test
  SRCS track_extension_test.cc
  DEPS densesfm_splatting densesfm_synth)

# Timing program (not run by CTest).
add_executable(splatting_bench splatting_bench.cc)
target_compile_options(splatting_bench PRIVATE ${DENSESFM_WARNING_FLAGS})
target_link_libraries(splatting_bench PRIVATE densesfm_splatting densesfm_synth)
