densesfm_add_library(NAME densesfm_io
  SRCS binary_stream.cc colmap_binary.cc colmap_text.cc colmap_model.cc ply.cc
  PUBLIC_DEPS densesfm_scene)

densesfm_add_test(NAME io_test
  SRCS colmap_binary_test.cc colmap_text_test.cc colmap_cli_roundtrip_test.cc ply_test.cc
       io_test_util.cc
  DEPS densesfm_io densesfm_mapping)
