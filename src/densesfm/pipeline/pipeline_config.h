#pragma once
// Options of every stage of `densesfm reconstruct` in one JSON document.
// `--print-config` prints PipelineConfigToJson of the defaults; `--config FILE`
// overrides any subset of it. Thread counts, the seed and the matching
// resolution appear once at the top level and are copied into each stage
// (Propagate), so they cannot disagree between stages; so does fix_intrinsics,
// which holds given intrinsics in every stage's bundle adjustment.

#include <cstdint>
#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

#include "densesfm/matching/matching_options.h"
#include "densesfm/pipeline/initial_sfm.h"
#include "densesfm/pipeline/pose_guided_matching.h"
#include "densesfm/pipeline/reregistration.h"
#include "densesfm/pipeline/sparse_rescue.h"
#include "densesfm/refinement/refinement_loop.h"
#include "densesfm/sfm/image_registration.h"
#include "densesfm/splatting/track_extension.h"
#include "densesfm/splatting/trainer.h"

namespace densesfm {

struct PipelineConfig {
  MatchingOptions matching;
  InitialSfmOptions initial_sfm;
  // Unknown-pose runs: images the mapper left out are registered by PnP on
  // lifted SIFT matches before the track extension (SparseRescueOptions).
  bool rescue_images = true;
  SparseRescueOptions rescue;
  // After the initial SfM (and the rescue): overlapping registered pairs
  // without matches are matched along the model's epipolar lines, and the
  // model is triangulated and adjusted again (PoseGuidedMatchingOptions).
  PoseGuidedMatchingOptions pose_guided;
  GaussianTrainerOptions gaussians;
  TrackExtensionOptions extension;
  IterativeRefinementOptions refinement;
  // Unknown-pose runs: after refinement iteration 1, images without a pose
  // are registered against the refined model (PnP) and bundle-adjusted.
  bool reregister_images = true;
  ReregistrationOptions reregistration;
  bool skip_extension = false;
  // Given intrinsics (initial_sfm.camera.camera_params, or the known-pose
  // model's) stay exactly as given in the initial SfM, re-registration and
  // every refinement bundle adjustment. Without it, --camera-params are only
  // the starting value that the bundle adjustments refine.
  bool fix_intrinsics = false;
  int num_threads = -1;  // -1: all hardware threads.
  uint64_t seed = 0;

  // Copies num_threads, seed and matching.max_image_size into the stages;
  // with fix_intrinsics, switches off every stage's intrinsics refinement.
  void Propagate();
  // Propagate()s a copy and checks every stage's options.
  void Check() const;
};

// Named option sets, applied over the defaults and under --config:
//   paper  the paper's schedule: supplementary §B.1's 6,000 Gaussian-splatting
//          iterations and the kernelized GP track refinement (§3.3.1)
//          instead of the default ray refinement;
//   fast   100 Gaussian-splatting iterations and one refinement iteration.
std::vector<std::string> PipelinePresetNames();
// Throws Error naming the preset and the known ones for an unknown name.
void ApplyPipelinePreset(const std::string& name, PipelineConfig* config);

// Every option, nested by stage ("matching", "initial_sfm", ...).
nlohmann::json PipelineConfigToJson(const PipelineConfig& config);

// Overrides the options present in `json`. Throws Error "<source>: ..." naming
// the dotted key for unknown keys and values of the wrong type.
void ApplyPipelineConfigJson(const nlohmann::json& json, const std::string& source,
                             PipelineConfig* config);
// Parses FILE (JSON) and applies it; parse errors name the file.
void ApplyPipelineConfigFile(const std::filesystem::path& path, PipelineConfig* config);

}  // namespace densesfm
