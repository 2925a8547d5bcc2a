densesfm_add_library(NAME densesfm_pipeline
  SRCS image_list.cc image_features.cc exif_focal.cc camera_sensors.cc camera_setup.cc initial_sfm.cc
       reregistration.cc sparse_rescue.cc pose_guided_matching.cc model_merging.cc
       photometric_check.cc
  PUBLIC_DEPS densesfm_scene densesfm_matching densesfm_mapping densesfm_sfm densesfm_ba
  PRIVATE_DEPS ${OpenCV_LIBS} OpenMP::OpenMP_CXX PkgConfig::EXIV2)

# Exiv2 also writes the EXIF tags of the test photos.
densesfm_add_test(NAME pipeline_test
  SRCS image_list_test.cc exif_focal_test.cc reregistration_test.cc sparse_rescue_test.cc
       pose_guided_matching_test.cc model_merging_test.cc
  DEPS densesfm_pipeline densesfm_synth densesfm_eval ${OpenCV_LIBS} PkgConfig::EXIV2)

# Separate binary: it renders scenes and runs COLMAP (seconds, not milliseconds).
densesfm_add_test(NAME initial_sfm_test
  SRCS initial_sfm_test.cc
  DEPS densesfm_pipeline densesfm_synth densesfm_io densesfm_eval)

# `densesfm reconstruct`: every stage end to end. A library of its own so the
# stage libraries above stay independent of splatting and refinement.
densesfm_add_library(NAME densesfm_reconstruct
  SRCS pipeline_config.cc reconstruct.cc run_forecast.cc
  PUBLIC_DEPS densesfm_pipeline densesfm_splatting densesfm_refinement nlohmann_json::nlohmann_json
  PRIVATE_DEPS densesfm_io densesfm_eval $<TARGET_NAME_IF_EXISTS:densesfm_report> ${OpenCV_LIBS})

densesfm_add_test(NAME reconstruct_test
  SRCS pipeline_config_test.cc reconstruct_test.cc run_forecast_test.cc
  DEPS densesfm_reconstruct densesfm_synth densesfm_io densesfm_eval)

if(DENSESFM_BUILD_BENCHMARKS)
  add_executable(rescue_probe ${PROJECT_SOURCE_DIR}/bench/rescue_probe.cc)
  target_compile_options(rescue_probe PRIVATE ${DENSESFM_WARNING_FLAGS})
  target_link_libraries(rescue_probe PRIVATE densesfm_pipeline densesfm_io)
  add_executable(pose_consistency_probe ${PROJECT_SOURCE_DIR}/bench/pose_consistency_probe.cc)
  target_compile_options(pose_consistency_probe PRIVATE ${DENSESFM_WARNING_FLAGS})
  target_link_libraries(pose_consistency_probe PRIVATE densesfm_pipeline densesfm_io OpenMP::OpenMP_CXX)
endif()
