# libFuzzer targets (configure with -DDENSESFM_FUZZ=ON and clang; see
# docs/RELIABILITY.md). The libraries under test are compiled with coverage
# instrumentation and ASan/UBSan; the fuzzers link libFuzzer's main().
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "DENSESFM_FUZZ needs clang: -DCMAKE_CXX_COMPILER=clang++")
endif()

set(DENSESFM_FUZZ_SANITIZERS -fsanitize=address,undefined -fno-sanitize-recover=all
    -fno-omit-frame-pointer)
set(DENSESFM_FUZZ_LIBS densesfm_util densesfm_scene densesfm_io densesfm_gt densesfm_matching)
set(DENSESFM_FUZZ_HAVE_CONFIG OFF)
if(TARGET densesfm_reconstruct AND EXISTS ${PROJECT_SOURCE_DIR}/src/densesfm/pipeline/pipeline_config.h)
  set(DENSESFM_FUZZ_HAVE_CONFIG ON)
  # Everything the config's option Check()s live in.
  list(APPEND DENSESFM_FUZZ_LIBS densesfm_reconstruct densesfm_pipeline densesfm_splatting
       densesfm_refinement densesfm_mapping densesfm_sfm densesfm_ba)
endif()
foreach(lib ${DENSESFM_FUZZ_LIBS})
  target_compile_options(${lib} PRIVATE -fsanitize=fuzzer-no-link ${DENSESFM_FUZZ_SANITIZERS})
endforeach()

find_package(ZLIB REQUIRED)  # make_seeds computes zip CRCs.

add_library(densesfm_fuzz_util STATIC fuzz_util.cc)
target_link_libraries(densesfm_fuzz_util PUBLIC densesfm_util)
target_compile_options(densesfm_fuzz_util PRIVATE ${DENSESFM_WARNING_FLAGS}
                       ${DENSESFM_FUZZ_SANITIZERS})

function(densesfm_add_fuzzer name)
  add_executable(${name} ${name}.cc)
  target_compile_options(${name} PRIVATE ${DENSESFM_WARNING_FLAGS} -fsanitize=fuzzer
                         ${DENSESFM_FUZZ_SANITIZERS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer ${DENSESFM_FUZZ_SANITIZERS})
  target_link_libraries(${name} PRIVATE densesfm_fuzz_util ${ARGN})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_property(GLOBAL APPEND PROPERTY DENSESFM_FUZZERS ${name})
endfunction()

densesfm_add_fuzzer(fuzz_colmap_text densesfm_io)
densesfm_add_fuzzer(fuzz_colmap_binary densesfm_io)
densesfm_add_fuzzer(fuzz_ply densesfm_io)
densesfm_add_fuzzer(fuzz_match_store densesfm_matching)
densesfm_add_fuzzer(fuzz_gt_text densesfm_gt)
densesfm_add_fuzzer(fuzz_gt_nerf densesfm_gt)
densesfm_add_fuzzer(fuzz_gt_npz densesfm_gt)
densesfm_add_fuzzer(fuzz_jpeg_structure densesfm_util)
if(DENSESFM_FUZZ_HAVE_CONFIG)
  densesfm_add_fuzzer(fuzz_pipeline_config densesfm_reconstruct)
endif()

# Regenerates the seed corpora: make_seeds <source>/fuzz/corpus (the config seeds
# come from `densesfm reconstruct --print-config`, see docs/RELIABILITY.md).
add_executable(make_seeds make_seeds.cc)
target_compile_options(make_seeds PRIVATE ${DENSESFM_WARNING_FLAGS} ${DENSESFM_FUZZ_SANITIZERS})
target_link_options(make_seeds PRIVATE ${DENSESFM_FUZZ_SANITIZERS})
target_link_libraries(make_seeds PRIVATE densesfm_fuzz_util densesfm_io densesfm_matching
                      ZLIB::ZLIB ${OpenCV_LIBS})
set_target_properties(make_seeds PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})

# The cheap fuzzers (no reconstruct stack) as one target: ninja fuzzers-core
add_custom_target(fuzzers-core DEPENDS fuzz_colmap_text fuzz_colmap_binary fuzz_ply
                  fuzz_match_store fuzz_gt_text fuzz_gt_nerf fuzz_gt_npz fuzz_jpeg_structure)
