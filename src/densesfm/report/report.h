#pragma once
// The reconstruction report: one self-contained HTML file (three.js and all
// scripts inlined, no network) with an interactive 3D view of the points and
// camera frustums, plots of the run's statistics and a header with the key
// numbers. Statistics come from the reconstruct command's summary.json;
// every key is optional, per-image observation counts come from the model.

#include <cstddef>
#include <filesystem>
#include <string>

#include "densesfm/scene/reconstruction.h"

namespace densesfm {

struct ReportOptions {
  // Points beyond this are subsampled uniformly (the page says so), keeping
  // the file small enough for a browser to open quickly.
  size_t max_points = 200000;
  std::string title = "densesfm reconstruction";
  void Check() const;
};

// Writes html_out atomically. summary_json may be empty (no summary); a given
// file that cannot be read, is not JSON, or has a known key of the wrong type
// throws Error naming the file and the key.
void WriteReport(const std::filesystem::path& summary_json, const Reconstruction& model,
                 const std::filesystem::path& html_out);
void WriteReport(const std::filesystem::path& summary_json, const Reconstruction& model,
                 const std::filesystem::path& html_out, const ReportOptions& options);

// The page as a string (what WriteReport writes).
std::string RenderReportHtml(const std::filesystem::path& summary_json, const Reconstruction& model,
                             const ReportOptions& options);

}  // namespace densesfm
