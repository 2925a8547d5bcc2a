densesfm_add_library(NAME densesfm_util
  SRCS string_util.cc atomic_file.cc logging.cc progress.cc jpeg_structure.cc shard.cc
  PUBLIC_DEPS fmt::fmt spdlog::spdlog)

densesfm_add_test(NAME util_test
  SRCS string_util_test.cc atomic_file_test.cc progress_test.cc jpeg_structure_test.cc shard_test.cc
  DEPS densesfm_util ${OpenCV_LIBS})
