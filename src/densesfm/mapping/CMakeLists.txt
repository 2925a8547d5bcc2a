densesfm_add_library(NAME densesfm_mapping
  SRCS colmap_process.cc colmap_database.cc match_quantization.cc incremental_mapping.cc
  PUBLIC_DEPS densesfm_scene densesfm_sfm
  PRIVATE_DEPS densesfm_io SQLite::SQLite3)

densesfm_add_test(NAME mapping_test
  SRCS match_quantization_test.cc colmap_database_test.cc incremental_mapping_test.cc
  DEPS densesfm_mapping densesfm_io SQLite::SQLite3)
