#pragma once
// Files embedded at build time (generated report_assets.cc, see CMakeLists.txt).

#include <string_view>

namespace densesfm::report_assets {

std::string_view ThreeJs();    // three.min.js from the pinned npm package.
std::string_view ReportJs();   // web/report.js: viewer, orbit control, plots.
std::string_view ReportCss();  // web/report.css.

}  // namespace densesfm::report_assets
