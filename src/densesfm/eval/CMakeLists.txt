densesfm_add_library(NAME densesfm_eval
  SRCS pose_auc.cc point_cloud_eval.cc model_stats.cc eval_json.cc
  PUBLIC_DEPS densesfm_scene nlohmann_json::nlohmann_json
  PRIVATE_DEPS densesfm_util nanoflann::nanoflann OpenMP::OpenMP_CXX)

densesfm_add_test(NAME eval_test
  SRCS pose_auc_test.cc point_cloud_eval_test.cc model_stats_test.cc
  DEPS densesfm_eval)
