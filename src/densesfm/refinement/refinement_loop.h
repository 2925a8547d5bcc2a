#pragma once
// The iterative refinement of paper §3.3: num_iterations rounds of
// {multi-view track refinement -> re-triangulation -> refiner}, with the
// release's window schedule (query search 15 -> 11 px, reference movement
// 7 -> 3) and filter thresholds (4 px, then 3 px; the paper says 3 px). The
// refiner follows COLMAP's incremental_model_refiner as the release calls it:
// up to 5 rounds of {bundle adjustment -> filter}, stopping once a round
// changes fewer than 0.05 % of the observations (paper §3.3.2;
// docs/DESIGN.md, "Refinement").
// Re-registration of images that are not in the model (the release runs
// COLMAP's image_registrator after iteration 0) needs the match store and is
// done by the callers (reconstruct; refine --matches) with RegisterImages.
// Not done: track completion/merging, which need the full match graph.

#include <functional>
#include <string>
#include <unordered_map>
#include <vector>

#include "densesfm/ba/bundle_adjustment.h"
#include "densesfm/refinement/photometric_polish.h"
#include "densesfm/refinement/ray_refinement.h"
#include "densesfm/refinement/track_refinement.h"

namespace densesfm {

struct IterativeRefinementOptions {
  TrackRefinementOptions refinement;  // Its matcher windows are set per iteration.
  int num_iterations = 2;
  // Per iteration; the last entry is reused when there are more iterations.
  std::vector<int> search_windows = {15, 11};
  std::vector<int> reference_windows = {7, 3};
  std::vector<double> filter_max_reproj_errors = {4.0, 3.0};
  // The paper's multi-view kernelized matcher (track_refinement.h); off by
  // default, where ray_refinement is more accurate (docs/BENCHMARKS.md,
  // "Triangulation"). Both off: BA + filter only, the "no refinement"
  // ablation of paper Tab. 3.
  bool refine_tracks = false;
  // After the matcher, align each query photometrically to the track's
  // reference (photometric_polish.h); also without refine_tracks.
  bool photometric_polish = false;
  // Then refine each track's depth along its reference ray, delete the tracks
  // that correlate nowhere, and re-measure the keypoints (ray_refinement.h).
  bool ray_refinement = true;
  RayRefinementOptions ray;
  // Only keypoints the track extension added are matched; the initial SfM's
  // (sub-pixel refined two-view matches) keep their position. The caller
  // fills refinement.fixed_keypoints_below (reconstruct: from the initial
  // stage's model).
  bool keep_matched_keypoints = false;
  PhotometricPolishOptions polish;
  bool run_bundle_adjustment = true;
  // Triangulation task: poses and intrinsics stay fixed, only points move.
  bool known_poses = false;
  // Re-triangulates every point from its refined keypoints (DLT) before the
  // bundle adjustment, keeping the old position when that fits better.
  bool retriangulate = true;
  int max_refiner_rounds = 5;
  double refiner_stop_ratio = 0.0005;  // Changed / all observations.
  // Stops the outer loop early when an iteration moved the keypoints less
  // than this on average (0: always run num_iterations).
  double min_mean_movement_px = 0.0;
  // Number of the first iteration in log lines; a caller that runs the
  // iterations one at a time (reconstruct's stages) sets it.
  int first_iteration_number = 1;
  // Its filter threshold is replaced by filter_max_reproj_errors[i].
  BundleAdjustmentOptions bundle_adjustment = DefaultBundleAdjustment();

  // Robust Cauchy loss at 1 px (the paper's rho), points/poses/focal refined.
  static BundleAdjustmentOptions DefaultBundleAdjustment();
  // Options of iteration i (0-based).
  TrackRefinementOptions RefinementForIteration(int iteration) const;
  // The ray refinement's options as the loop runs it (keypoints projected
  // under known poses, matched keypoints kept when asked).
  RayRefinementOptions RayRefinementInLoop() const;
  BundleAdjustmentOptions BundleAdjustmentForIteration(int iteration) const;
  double FilterThresholdForIteration(int iteration) const;
  void Check() const;
};

// The model at one point of the loop.
struct LoopStatistics {
  size_t num_points = 0;
  size_t num_observations = 0;
  double mean_reprojection_error = 0.0;  // Pixels.
  std::string Report() const;
};
LoopStatistics ComputeLoopStatistics(const Reconstruction& reconstruction);

// Per image, the reprojection error of each 2-D point in pixels (NaN where it
// observes no 3-D point): a model's errors, kept to compare a later model with.
using ObservationErrors = std::unordered_map<image_t, std::vector<float>>;
ObservationErrors ComputeObservationErrors(const Reconstruction& reconstruction);

// Mean reprojection error, before and after, of the observations (image and
// 2-D point index) that both models hold with a finite error. Observations a
// filter removed or a later step added do not enter, so the two means say
// what refinement did to the same measurements.
struct SharedObservationErrors {
  size_t num_observations = 0;
  double mean_before_px = 0.0;
  double mean_after_px = 0.0;
};
SharedObservationErrors CompareObservationErrors(const ObservationErrors& before,
                                                 const Reconstruction& after);

struct IterationSummary {
  TrackRefinementStats refinement;
  PhotometricPolishStats polish;  // Empty when the polish is off.
  RayRefinementStats ray;         // Empty when the ray refinement is off.
  size_t num_retriangulated = 0;  // Points whose DLT position was kept.
  int num_refiner_rounds = 0;
  double bundle_adjustment_seconds = 0.0;  // All rounds.
  LoopStatistics after;                    // After the refiner.
  std::string Report() const;
};

struct IterativeRefinementSummary {
  double feature_seconds = 0.0;  // Over all iterations (maps are recomputed per iteration).
  size_t feature_bytes = 0;      // Memory of one iteration's feature maps.
  LoopStatistics before;
  std::vector<IterationSummary> iterations;
  std::vector<TrackRefinementStats> refinement;            // One per iteration.
  std::vector<BundleAdjustmentSummary> bundle_adjustment;  // Every refiner round.
  bool stopped_early = false;                              // min_mean_movement_px reached.
};

using IterationCallback = std::function<void(int iteration, const IterationSummary&)>;
// Moves the keypoints as RefineTracks(options, loader, ...) would, e.g. by
// applying the chunks of a sharded matching (track_shards.h).
using TrackMatching =
    std::function<TrackRefinementStats(const TrackRefinementOptions&, Reconstruction*)>;
// Changes the model as RefineTracksAlongRays(options, loader, ...) would.
using RayTrackRefinement =
    std::function<RayRefinementStats(const RayRefinementOptions&, Reconstruction*)>;
// Replacements for the per-track steps of the first iteration (e.g. chunks
// of a sharded run, sharded_refinement.h); empty ones run as usual.
struct TrackSteps {
  TrackMatching match_tracks;      // For RefineTracks.
  RayTrackRefinement refine_rays;  // For RefineTracksAlongRays.
};

// Feature maps are computed once and reused by every iteration.
IterativeRefinementSummary RunIterativeRefinement(const IterativeRefinementOptions& options,
                                                  const ImageLoader& loader,
                                                  Reconstruction* reconstruction,
                                                  const RefinementProgress& progress = {},
                                                  const IterationCallback& on_iteration = {},
                                                  const TrackSteps& track_steps = {});

// Re-triangulates each point from its current keypoints; returns how many
// moved (those whose new position has a lower summed reprojection error).
size_t RetriangulatePoints(Reconstruction* reconstruction);

}  // namespace densesfm
