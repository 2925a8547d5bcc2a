# LibTorch is confined to torch_matcher.cc (one slow TU); without it the stub
# reports a clear error for --matcher torchscript:PATH.
if(DENSESFM_WITH_TORCH)
  set(DENSESFM_TORCH_MATCHER_SRC torch_matcher.cc)
else()
  set(DENSESFM_TORCH_MATCHER_SRC torch_matcher_stub.cc)
endif()

densesfm_add_library(NAME densesfm_matching
  SRCS matching_options.cc sparse_geometry.cc coarse_matcher.cc descriptor_dots.cc epipm.cc sampling.cc subpixel.cc match_store.cc retrieval.cc
       image_loader.cc match_images.cc learned_matcher.cc ${DENSESFM_TORCH_MATCHER_SRC}
  PUBLIC_DEPS densesfm_scene ${OpenCV_LIBS}
  PRIVATE_DEPS OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json)
if(DENSESFM_WITH_TORCH)
  target_link_libraries(densesfm_matching PRIVATE torch)
  # LibTorch defines _GLIBCXX_USE_CXX11_ABI, which voids the shared header.
  set_target_properties(densesfm_matching PROPERTIES DISABLE_PRECOMPILE_HEADERS ON)
endif()
# SIFT matching's dot products also get an AVX2/FMA build, chosen at run time.
target_link_libraries(densesfm_matching PRIVATE Eigen3::Eigen)
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  target_sources(densesfm_matching PRIVATE descriptor_dots_avx2.cc)
  set_source_files_properties(descriptor_dots_avx2.cc PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma"
    SKIP_PRECOMPILE_HEADERS ON)
  set_source_files_properties(descriptor_dots.cc PROPERTIES COMPILE_DEFINITIONS DENSESFM_DOTS_AVX2)
endif()

densesfm_add_test(NAME matching_test
  SRCS test_scenes.cc epipm_test.cc sampling_test.cc match_store_test.cc match_images_test.cc
       learned_matcher_test.cc synthetic_accuracy_test.cc sparse_geometry_test.cc
       subpixel_test.cc coarse_matcher_test.cc retrieval_test.cc
  DEPS densesfm_matching densesfm_synth)

# The test builds its own TorchScript module, so it needs LibTorch headers too.
if(DENSESFM_WITH_TORCH)
  densesfm_add_test(NAME matching_torch_test SRCS torch_matcher_test.cc
    DEPS densesfm_matching torch)
  set_target_properties(matching_torch_test PROPERTIES DISABLE_PRECOMPILE_HEADERS ON)
endif()

if(DENSESFM_BUILD_BENCHMARKS)
  add_executable(match_pair ${PROJECT_SOURCE_DIR}/bench/match_pair.cc)
  target_compile_options(match_pair PRIVATE ${DENSESFM_WARNING_FLAGS})
  target_link_libraries(match_pair PRIVATE densesfm_matching)
endif()

# Test-set builder for bench/memory.sh (small; always built, like splatting_bench).
add_executable(make_large_scene ${PROJECT_SOURCE_DIR}/bench/make_large_scene.cc)
target_compile_options(make_large_scene PRIVATE ${DENSESFM_WARNING_FLAGS})
target_link_libraries(make_large_scene PRIVATE ${OpenCV_LIBS})
