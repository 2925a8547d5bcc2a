densesfm_add_library(NAME densesfm_eval
  SRCS pose_auc.cc point_cloud_eval.cc mesh_distance.cc observation_eval.cc model_stats.cc
       eval_json.cc
  PUBLIC_DEPS densesfm_scene densesfm_io nlohmann_json::nlohmann_json
  PRIVATE_DEPS densesfm_util densesfm_gt nanoflann::nanoflann CGAL::CGAL OpenMP::OpenMP_CXX)

densesfm_add_test(NAME eval_test
  SRCS pose_auc_test.cc point_cloud_eval_test.cc mesh_distance_test.cc observation_eval_test.cc
       model_stats_test.cc
  DEPS densesfm_eval)
