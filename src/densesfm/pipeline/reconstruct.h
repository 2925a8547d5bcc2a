#pragma once
// `densesfm reconstruct`: photos -> dense matches -> initial SfM -> track
// extension by Gaussian-splatting visibility -> iterative refinement (paper
// §3.1-3.3), as resumable stages under one output folder:
//
//   OUTPUT/stages/matches/      match store (one atomic file per pair) + DONE
//   OUTPUT/stages/initial/      model/ (COLMAP binary), coarse/, stage.json, DONE
//   OUTPUT/stages/extended/     model/, gaussians.ply, stage.json, DONE
//   OUTPUT/stages/refined-N/    model/, stage.json, DONE
//   OUTPUT/stages/refined-N.shards/  track chunks of --refine-shard runs, until N is done
//   OUTPUT/sparse/ sparse-txt/ points.ply gaussians.ply summary.json report.html logs/
//
// Every stage but matching is built in "<stage>.tmp" and renamed into place
// once DONE is written, so a killed run leaves either a finished stage or
// nothing. Later stages always read their input back from the previous stage
// folder, so a resumed run computes from exactly the bytes an uninterrupted
// run used.

#include <filesystem>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "densesfm/pipeline/pipeline_config.h"
#include "densesfm/pipeline/reregistration.h"
#include "densesfm/refinement/ray_refinement.h"
#include "densesfm/scene/reconstruction.h"
#include "densesfm/util/shard.h"

namespace densesfm {

struct ReconstructOptions {
  std::filesystem::path image_dir;
  std::filesystem::path output_dir;
  std::filesystem::path known_poses;  // COLMAP model; empty: unknown poses.
  // Match store filled beforehand by `densesfm match` (e.g. one shard per
  // cluster task); missing pairs are matched into it. Empty: stages/matches.
  std::filesystem::path match_store;
  PipelineConfig config;
  // Stop once this stage (matches, initial, extended, refined-N) is finished,
  // without the final products; empty: run every stage.
  std::string stop_after;
  // Match only this shard of the tracks of the first unfinished refinement
  // stage (into stages/refined-N.shards/) and stop; the earlier stages must
  // be finished. A refinement stage applies the chunks it finds, matching
  // the missing shards itself, so its model is the unsharded one.
  std::optional<Shard> refine_shard;
  // Continue a previous run in output_dir (finished stages are kept).
  bool resume = false;
  // Replace a previous densesfm output (other files in the folder are kept).
  bool overwrite = false;
  std::string version;       // Written to summary.json.
  std::string command_line;  // Written to summary.json.
};

struct ReconstructResult {
  // What was done when the run stopped early (stop_after, refine_shard);
  // then model and summary are empty.
  std::string stopped;
  Reconstruction model;
  nlohmann::json summary;      // As written to summary.json.
  std::string Report() const;  // A few lines for the terminal.
};

// Runs (or resumes) every stage. Throws Error for bad input, an output folder
// that holds unrelated files or a previous run without resume/overwrite, a
// resume whose inputs or options differ, and stage failures.
ReconstructResult RunReconstruct(const ReconstructOptions& options);

// What a refinement stage's stage.json and refine_summary.json say of the ray
// refinement; null when it did not run.
nlohmann::json RayRefinementJson(const RayRefinementStats& stats);
// What stage.json (refined-1) and refine_summary.json say of a re-registration;
// null when no image was missing.
nlohmann::json ReregistrationJson(const ReregistrationResult& result);
// What stage.json (initial) and `densesfm map`'s summary.json say of a sparse rescue.
nlohmann::json SparseRescueJson(const SparseRescueSummary& summary);
// The same for pose-guided matching.
nlohmann::json PoseGuidedJson(const PoseGuidedSummary& summary);
// The initial SfM's model merging, for stage.json and `map`'s summary.
nlohmann::json ModelMergingJson(const ModelMergingSummary& summary);
// What they say of each camera's starting focal length ("cameras"): id, size,
// images, focal_px, focal_source and, for EXIF sources, the image and device.
nlohmann::json CameraFocalPriorsJson(const std::vector<CameraFocalPrior>& priors);

// Checks the output folder and creates it; returns true if a previous run
// is being resumed. Exposed for tests.
bool PrepareOutputFolder(const std::filesystem::path& output, bool resume, bool overwrite);

// Peak resident set size of this process in MiB (VmHWM), 0 if unknown.
double PeakRssMegabytes();
// User + system CPU seconds of this process and of its finished children.
double CpuSeconds();
// Restarts the peak-RSS counter (Linux /proc/self/clear_refs), so the next
// PeakRssMegabytes() is the peak since this call; false if unsupported.
bool ResetPeakRss();

}  // namespace densesfm
