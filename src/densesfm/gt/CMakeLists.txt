find_package(ZLIB REQUIRED)

densesfm_add_library(NAME densesfm_gt
  SRCS gt_import.cc dtu_nerf.cc projection.cc npz.cc image_size.cc
  PUBLIC_DEPS densesfm_scene
  PRIVATE_DEPS ZLIB::ZLIB nlohmann_json::nlohmann_json)

densesfm_add_test(NAME gt_test
  SRCS gt_import_test.cc formats_test.cc npz_regression_test.cc
  DEPS densesfm_gt ZLIB::ZLIB)
