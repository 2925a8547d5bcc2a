#pragma once
// Coarse poses for unknown-pose input (paper §3.1): quantized dense matches are
// written to a COLMAP 3.8 database, verified by `colmap matches_importer` (or
// taken as verified), and registered by `colmap mapper` on the CPU. The model
// with the most registered images is returned.

#include <filesystem>
#include <string>
#include <vector>

#include "densesfm/mapping/match_quantization.h"
#include "densesfm/scene/reconstruction.h"

namespace densesfm {

struct IncrementalMappingOptions {
  // Snap radius at the matching resolution (paper and DFSfM: r = 4).
  double quantization_radius = 4.0;
  // Let COLMAP estimate two-view geometry with RANSAC (matches_importer);
  // otherwise the matches are written as already verified inliers.
  bool colmap_verification = true;
  double verification_max_error = 4.0;  // px; DFSfM uses 4 (texture-poor) to 10 (ETH3D).
  int verification_max_num_trials = 20000;
  double verification_min_inlier_ratio = 0.1;
  int min_num_matches = 15;
  // Cap on the quantized matches per pair given to COLMAP, by consistent
  // keypoint subsets (see CapMatchesPerPair); 0: no cap. COLMAP only gives the coarse
  // poses: the raw matches are triangulated and adjusted afterwards.
  size_t max_matches_per_pair = 0;
  // Cap on all quantized matches given to COLMAP: above it every pair keeps
  // at most the same number (the largest that fits), by the consistent
  // keypoint subsets of max_matches_per_pair. The mapper's time grows with
  // the matches and with the points of its global bundle adjustments; on the
  // 100-view dino subset, of 3.4 M quantized matches, 0.96 M map in 10
  // minutes and 0.29 M in 3.3, at about the same initial AUC
  // (docs/BENCHMARKS.md, "Scale").
  // Scenes of a few dozen views stay below the cap. 0: no cap.
  size_t max_total_matches = 1000000;
  // COLMAP mapper thresholds (px); quantization adds up to r*s/sqrt(2) of error.
  double init_max_error = 4.0;
  double abs_pose_max_error = 12.0;
  double filter_max_reproj_error = 4.0;
  bool ignore_two_view_tracks = true;
  int min_model_size = 3;
  // COLMAP runs a global BA whenever the model grew by this factor in images
  // or points since the last one, repeated up to ba_global_max_refinements
  // times. The defaults are COLMAP's: fewer global BAs make the mapper faster
  // but its model on narrow-baseline scenes less accurate and less stable
  // (docs/BENCHMARKS.md, "What did not help").
  double ba_global_ratio = 1.1;
  int ba_global_max_refinements = 5;
  // Relative cost change at which the mapper's local and global bundle
  // adjustments stop (Ceres' function tolerance). 0 is COLMAP's default:
  // they run to their iteration limits (25 local, 50 global).
  double ba_function_tolerance = 0.0;
  bool refine_intrinsics = true;  // False keeps user-given intrinsics fixed.
  // When the mapper refined intrinsics and images outside its largest model
  // have verified pairs (with it or among themselves), map again with the
  // intrinsics fixed at the first model's focal length (no distortion); the
  // retry's models are kept when their largest is larger, or as large and
  // they hold more images together.
  // Self-calibration drifts with narrow fields of view and then registers few
  // images; densesfm's own BA refines the intrinsics afterwards.
  bool retry_with_fixed_intrinsics = true;
  int num_threads = -1;  // -1: all cores.
  // Threads of the COLMAP steps (two-view verification and mapper). One,
  // because with more their RANSAC and mapping, and with them densesfm's
  // initial SfM, differ from run to run, while the mapper's bundle
  // adjustments gain little from more cores (docs/BENCHMARKS.md, "Initial
  // SfM"). 0: num_threads.
  int colmap_num_threads = 1;

  void Check() const;
};

struct MappingImage {
  image_t image_id = kInvalidImageId;
  std::string name;
  camera_t camera_id = kInvalidCameraId;
  double matching_scale = 1.0;  // Original pixels per matching-resolution pixel.
};

struct IncrementalMappingResult {
  Reconstruction model;  // Cameras, registered images, COLMAP's (quantized) points.
  // COLMAP's other models, largest first (they may share images with `model`).
  std::vector<Reconstruction> other_models;
  std::vector<std::string> unregistered_images;  // Images outside `model`.
  size_t num_models = 0;
  size_t num_keypoints = 0;
  size_t num_verified_pairs = 0;
  size_t first_pass_registered = 0;    // Images of the model with refined intrinsics.
  bool fixed_intrinsics_pass = false;  // The retry's model was kept.
};

// Intrinsics for the retry: each camera takes the focal length of the same
// camera in `model` (or, when absent, the median focal length relative to
// the image size of the model's cameras), keeps its principal point, and
// has its distortion parameters zeroed.
std::vector<Camera> CamerasForFixedIntrinsicsRetry(const std::vector<Camera>& cameras,
                                                   const Reconstruction& model);

// The quantized matches given to COLMAP, with max_matches_per_pair and
// max_total_matches applied.
QuantizedMatches QuantizeForColmap(const std::vector<MappingImage>& images,
                                   const std::vector<ImagePairCoordinateMatches>& pairs,
                                   const IncrementalMappingOptions& options);

// cameras: one entry per camera_id used by images; prior_focal_length tells
// COLMAP to trust the given focal lengths. Work files and COLMAP's log go to
// work_dir (created). Throws Error when COLMAP fails or registers nothing.
IncrementalMappingResult RunIncrementalMapping(const IncrementalMappingOptions& options,
                                               const std::vector<Camera>& cameras,
                                               bool prior_focal_length,
                                               const std::vector<MappingImage>& images,
                                               const std::vector<ImagePairCoordinateMatches>& pairs,
                                               const std::filesystem::path& image_dir,
                                               const std::filesystem::path& work_dir);

}  // namespace densesfm
