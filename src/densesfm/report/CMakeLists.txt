# The self-contained HTML report. three.js comes from npm (pinned in
# web/package.json + package-lock.json) and is embedded into the library at
# build time, so report.html works offline and the program needs no files.
set(DENSESFM_THREE_VERSION 0.149.0)
set(DENSESFM_THREE_JS "" CACHE FILEPATH
  "three.min.js to embed in the report (default: the pinned npm package)")

set(web_dir ${CMAKE_CURRENT_SOURCE_DIR}/web)
set(three_js "${DENSESFM_THREE_JS}")
if(NOT three_js)
  set(three_js ${web_dir}/node_modules/three/build/three.min.js)
  if(NOT EXISTS ${three_js})
    # Not installed by scripts/install-deps.sh: install it into the build tree.
    set(npm_dir ${CMAKE_CURRENT_BINARY_DIR}/web)
    set(three_js ${npm_dir}/node_modules/three/build/three.min.js)
    if(NOT EXISTS ${three_js})
      find_program(DENSESFM_NPM npm)
      if(NOT DENSESFM_NPM)
        message(FATAL_ERROR "densesfm_report: three.js ${DENSESFM_THREE_VERSION} is not installed "
          "(src/densesfm/report/web/node_modules) and npm was not found; run scripts/install-deps.sh")
      endif()
      file(MAKE_DIRECTORY ${npm_dir})
      configure_file(${web_dir}/package.json ${npm_dir}/package.json COPYONLY)
      configure_file(${web_dir}/package-lock.json ${npm_dir}/package-lock.json COPYONLY)
      message(STATUS "densesfm_report: npm ci (three@${DENSESFM_THREE_VERSION}) in ${npm_dir}")
      execute_process(
        COMMAND ${DENSESFM_NPM} ci --no-audit --no-fund --ignore-scripts --loglevel=error
        WORKING_DIRECTORY ${npm_dir} RESULT_VARIABLE npm_result)
      if(NOT npm_result EQUAL 0 OR NOT EXISTS ${three_js})
        message(FATAL_ERROR "densesfm_report: 'npm ci' in ${npm_dir} failed (${npm_result}); "
          "the report cannot be built without three.js")
      endif()
    endif()
  endif()
  # A stale node_modules from an older lock file would silently embed another version.
  get_filename_component(three_dir ${three_js} DIRECTORY)
  file(READ ${three_dir}/../package.json three_package)
  string(JSON three_found_version GET "${three_package}" version)
  if(NOT three_found_version STREQUAL DENSESFM_THREE_VERSION)
    message(FATAL_ERROR "densesfm_report: found three.js ${three_found_version} at ${three_js}, "
      "need ${DENSESFM_THREE_VERSION}; rerun scripts/install-deps.sh (delete the old node_modules)")
  endif()
endif()

set(assets_cc ${CMAKE_CURRENT_BINARY_DIR}/report_assets.cc)
set(asset_files ${three_js} ${web_dir}/report.js ${web_dir}/report.css)
add_custom_command(OUTPUT ${assets_cc}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${assets_cc}
    "-DASSETS=ThreeJs=${three_js}|ReportJs=${web_dir}/report.js|ReportCss=${web_dir}/report.css"
    -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
  DEPENDS ${asset_files} ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
  COMMENT "Embedding three.js and the report's scripts"
  VERBATIM)

densesfm_add_library(NAME densesfm_report
  SRCS report.cc ${assets_cc}
  PUBLIC_DEPS densesfm_scene
  PRIVATE_DEPS densesfm_util nlohmann_json::nlohmann_json)
target_compile_definitions(densesfm_report PRIVATE
  DENSESFM_THREE_VERSION="${DENSESFM_THREE_VERSION}")

# Tests live in tests/report/: a unit test of the HTML and a headless-Chromium test.
densesfm_add_test(NAME report_test
  SRCS ${PROJECT_SOURCE_DIR}/tests/report/report_test.cc
       ${PROJECT_SOURCE_DIR}/tests/report/report_test_model.cc
  DEPS densesfm_report nlohmann_json::nlohmann_json)
densesfm_add_test(NAME report_browser_test
  SRCS ${PROJECT_SOURCE_DIR}/tests/report/report_browser_test.cc
       ${PROJECT_SOURCE_DIR}/tests/report/report_test_model.cc
  DEPS densesfm_report opencv_core opencv_imgcodecs)
