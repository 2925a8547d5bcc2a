# CGAL's interface adds -frounding-math; its own library (without the shared
# precompiled header, which is built without that flag) keeps it to this file.
add_library(densesfm_mesh_distance STATIC mesh_distance.cc)
target_include_directories(densesfm_mesh_distance PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_compile_options(densesfm_mesh_distance PRIVATE ${DENSESFM_WARNING_FLAGS})
target_link_libraries(densesfm_mesh_distance PUBLIC densesfm_io Eigen3::Eigen
                      PRIVATE densesfm_util CGAL::CGAL OpenMP::OpenMP_CXX)

densesfm_add_library(NAME densesfm_eval
  SRCS pose_auc.cc point_cloud_eval.cc observation_eval.cc model_stats.cc intrinsics_eval.cc
       eval_json.cc match_precision.cc
  PUBLIC_DEPS densesfm_scene densesfm_io densesfm_matching densesfm_mesh_distance
              nlohmann_json::nlohmann_json
  PRIVATE_DEPS densesfm_util densesfm_gt nanoflann::nanoflann OpenMP::OpenMP_CXX)

densesfm_add_test(NAME eval_test
  SRCS pose_auc_test.cc point_cloud_eval_test.cc mesh_distance_test.cc observation_eval_test.cc
       model_stats_test.cc intrinsics_eval_test.cc match_precision_test.cc
  DEPS densesfm_eval)
