#pragma once
// Stage 1 of Dense-SfM (paper §3.1 end, §3.3.2): from verified dense matches
// to a first model. Unknown poses: quantized matches -> COLMAP incremental
// mapping for coarse poses and intrinsics. Known poses: taken from a model.
// Then the RAW (unquantized) matches are turned into tracks, triangulated,
// bundle adjusted (robust loss) and filtered (eps_f = 3 px).

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "densesfm/ba/bundle_adjustment.h"
#include "densesfm/mapping/incremental_mapping.h"
#include "densesfm/matching/match_store.h"
#include "densesfm/pipeline/camera_setup.h"
#include "densesfm/pipeline/model_merging.h"
#include "densesfm/scene/reconstruction.h"
#include "densesfm/sfm/triangulation.h"

namespace densesfm {

struct InitialSfmOptions {
  CameraSetupOptions camera;
  IncrementalMappingOptions mapping;
  // Unknown poses: the mapper's further models joined to the largest one
  // (SIFT at the matching resolution, default settings).
  ModelMergingOptions merging;
  TriangulationOptions triangulation;
  // Defaults of InitialSfmOptions() (not of BundleAdjustmentOptions): Cauchy
  // loss at 1 px, eps_f = 3 px, minimum track length 2.
  BundleAdjustmentOptions ba = DefaultBundleAdjustmentOptions();
  // Longest side of the matching resolution the matches were computed at
  // (`densesfm match --max-image-size`); sets the quantization step r * s.
  int matching_max_image_size = 840;
  // Tracks of the raw matches triangulated at most, the longest first
  // (KeepLongestTracks). Points grow with the images times the matched pixels
  // of each, and every later stage with the points; on hundreds of images the
  // budget bounds them, while the shared scenes (at most 0.5 M tracks) keep
  // all. 0: no limit.
  size_t max_points = 2000000;
  // BA + filter rounds (stopping early when a filter removes nothing): a round
  // after the filter re-fits the poses without the observations it removed, as
  // COLMAP's mapper alternates BA and filtering (docs/BENCHMARKS.md,
  // "Initial SfM").
  int ba_rounds = 3;
  // User-given intrinsics stay fixed (unknown-pose mode).
  bool fix_intrinsics = false;
  // Known-pose mode: also refine the model's intrinsics (poses stay fixed).
  bool refine_intrinsics_known = false;
  // Colours of the points sampled from the images.
  bool extract_colors = true;
  int num_threads = -1;  // -1: all cores (COLMAP and Ceres).

  static BundleAdjustmentOptions DefaultBundleAdjustmentOptions();
  void Check() const;
};

struct InitialSfmTimings {
  double read_matches_seconds = 0.0;
  double mapping_seconds = 0.0;  // COLMAP (0 with known poses).
  double tracks_seconds = 0.0;
  double triangulation_seconds = 0.0;
  double ba_seconds = 0.0;  // Including the filter.
  double colors_seconds = 0.0;
  double total_seconds = 0.0;
};

struct InitialSfmSummary {
  bool known_poses = false;
  size_t num_input_images = 0;
  size_t num_pairs = 0;    // Pairs with matches in the store.
  size_t num_matches = 0;  // Raw matches over those pairs.
  size_t num_registered_images = 0;
  std::vector<std::string> unregistered_images;  // Input images without a pose.
  size_t num_tracks = 0;
  size_t num_triangulated_points = 0;  // Before BA and filtering.
  size_t num_points = 0;
  size_t num_observations = 0;
  double mean_track_length = 0.0;
  double mean_reprojection_error = 0.0;  // Pixels, final model.
  std::string mapping_log;               // COLMAP's log file (unknown poses).
  // Unknown poses: images of the mapper's first model, and whether the retry
  // with fixed intrinsics gave the model (IncrementalMappingOptions).
  size_t mapping_first_pass_registered = 0;
  bool mapping_fixed_intrinsics_retry = false;
  ModelMergingSummary merging;  // Unknown poses, when the mapper made several models.
  // Unknown poses: each camera's starting focal length and where it came
  // from (EXIF, the default guess or --camera-params).
  std::vector<CameraFocalPrior> focal_priors;
  TriangulationSummary triangulation;
  BundleAdjustmentSummary ba;  // The last round; its filter counts sum over all rounds.
  int ba_rounds = 0;           // Rounds run.
  InitialSfmTimings timings;
  std::string Report() const;  // A few lines for the terminal.
};

struct InitialSfmResult {
  Reconstruction model;
  // COLMAP's model from quantized matches (unknown poses), or the known-pose
  // input restricted to the image folder; with COLMAP's points.
  Reconstruction coarse_model;
  // Matches the initial SfM found itself and triangulated with the stored
  // ones: the SIFT matches that joined the mapper's models (model merging).
  std::vector<PairMatches> merge_links;
  InitialSfmSummary summary;
};

// Matches as read from a store, restricted to successful pairs.
std::vector<PairMatches> ReadStoredMatches(const MatchStore& store);
// The pairs whose two images both have ids, with coordinates as given.
std::vector<ImagePairCoordinateMatches> ToCoordinatePairs(
    const std::vector<PairMatches>& matches, const std::map<std::string, image_t>& id_of_name);

// `matches` name images relative to image_dir. known_poses: a COLMAP model
// whose images (by name) give poses and intrinsics. Work files (COLMAP's
// database and log) go to work_dir. Throws Error when COLMAP is missing or
// fails, nothing registers, there are no matches, or names do not match the
// image folder.
InitialSfmResult RunInitialSfm(const InitialSfmOptions& options,
                               const std::filesystem::path& image_dir,
                               const std::vector<PairMatches>& matches,
                               const std::optional<Reconstruction>& known_poses,
                               const std::filesystem::path& work_dir);
// The same on images already listed by ListInputImages(image_dir).
InitialSfmResult RunInitialSfm(const InitialSfmOptions& options,
                               const std::filesystem::path& image_dir,
                               const std::vector<ListedImage>& images,
                               const std::vector<PairMatches>& matches,
                               const std::optional<Reconstruction>& known_poses,
                               const std::filesystem::path& work_dir);

// Triangulates `matches` (raw, all pairs) again into result's poses and
// cameras and bundle-adjusts as RunInitialSfm does, e.g. after pose-guided
// matching added pairs. Points of images that no successful pair of
// `matches` reaches (those registered by the sparse rescue alone) are carried
// over, so no registered image loses its observations. Updates the summary's
// model counts and its triangulation and BA parts.
void RetriangulateInitialModel(const InitialSfmOptions& options,
                               const std::filesystem::path& image_dir,
                               const std::vector<PairMatches>& matches, InitialSfmResult* result);

}  // namespace densesfm
