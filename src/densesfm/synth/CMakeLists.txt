# Write() lives in its own object file so that code which only renders does
# not pull in the io writers.
densesfm_add_library(NAME densesfm_synth
  SRCS synthetic_scene.cc synthetic_scene_write.cc depth_map.cc
  PUBLIC_DEPS densesfm_scene densesfm_io ${OpenCV_LIBS}
  PRIVATE_DEPS OpenMP::OpenMP_CXX)
# SyntheticScene::Geometry derives from a type local to this file, which GCC
# only accepts in the file's own translation unit.
set_source_files_properties(synthetic_scene.cc PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)

densesfm_add_test(NAME synth_test
  SRCS synthetic_scene_test.cc depth_map_test.cc
  DEPS densesfm_synth)

# Separate binary: it needs the io library's writers and readers.
densesfm_add_test(NAME synth_write_test
  SRCS synthetic_scene_write_test.cc
  DEPS densesfm_synth densesfm_io)
