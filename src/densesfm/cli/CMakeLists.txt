configure_file(${CMAKE_CURRENT_SOURCE_DIR}/version.h.in
  ${CMAKE_CURRENT_BINARY_DIR}/include/densesfm/version.h @ONLY)

add_executable(densesfm
  main.cc
  import_gt_command.cc
  evaluate_command.cc
  synth_command.cc
  model_convert_command.cc
  match_command.cc
  map_command.cc
  refine_command.cc
  extend_command.cc
  reconstruct_command.cc)
target_include_directories(densesfm PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/include)
target_compile_options(densesfm PRIVATE ${DENSESFM_WARNING_FLAGS})
target_link_libraries(densesfm PRIVATE
  densesfm_util densesfm_scene densesfm_io densesfm_gt densesfm_eval densesfm_synth
  densesfm_matching densesfm_pipeline densesfm_refinement
  densesfm_splatting densesfm_reconstruct
  CLI11::CLI11 ${OpenCV_LIBS})
densesfm_reuse_pch(densesfm densesfm_pch_lib)
# The README promises the program at build/densesfm.
set_target_properties(densesfm PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})

if(DENSESFM_BUILD_TESTS)
  # End-to-end checks of the program itself live in tests/cli/*.sh.
  file(GLOB DENSESFM_CLI_TESTS ${PROJECT_SOURCE_DIR}/tests/cli/*.sh)
  foreach(script ${DENSESFM_CLI_TESTS})
    get_filename_component(test_name ${script} NAME_WE)
    add_test(NAME cli.${test_name}
      COMMAND bash ${script} $<TARGET_FILE:densesfm>
      WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
    # The end-to-end scripts take 5-70 s each; without CTest's timing history
    # (a fresh build folder) a high cost starts them first, so the short unit
    # tests fill the other core instead of all waiting for the last script.
    set_tests_properties(cli.${test_name} PROPERTIES COST 100)
  endforeach()
  set_tests_properties(cli.reconstruct PROPERTIES COST 1000)
  # scripts/slurm/submit.sh on Slurm daemons the test starts itself; exit 77
  # where they cannot start.
  add_test(NAME slurm.pipeline
    COMMAND bash ${PROJECT_SOURCE_DIR}/tests/slurm/pipeline.sh $<TARGET_FILE:densesfm>
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(slurm.pipeline PROPERTIES COST 1000 SKIP_RETURN_CODE 77)
endif()
