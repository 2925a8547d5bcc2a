#pragma once
// Photometric refinement of each track along its reference ray. The
// reference keypoint names a surface point; its depth along the reference
// view's ray is searched so that a small reference patch, carried onto the
// surface's tangent plane (normal from the neighbouring 3-D points) and into
// every other view of the track, correlates best there (mean ZNCC over the
// views). The plane-induced warp keeps the patches comparable across wide
// baselines and slanted surfaces, where fixed square windows are biased, and
// the search is one-dimensional, so there is no aperture problem. The track's
// other keypoints then become the refined point's projections (poses known),
// or each is measured in its view by a small 2-D search of the warped patch
// around that projection, so that bundle adjustment still sees each view's own
// evidence for poses and intrinsics. See docs/DESIGN.md, "Track refinement".

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "densesfm/refinement/track_refinement.h"
#include "densesfm/scene/reconstruction.h"

namespace densesfm {

struct RayRefinementOptions {
  int patch_radius = 3;  // (2r+1)^2 reference pixels.
  // Depths searched: the current one +- the depth that moves the point this
  // far in the view where it moves most.
  double search_range_px = 3.0;
  double coarse_step_px = 0.5;  // Sample spacing of the first pass (same view).
  double min_score = 0.6;       // Mean ZNCC over the views at the best depth.
  // A second local maximum of the coarse scores, at least rival_separation_px
  // (in the view where the point moves most) from the best, within this of the
  // best makes the track ambiguous (repeated texture along the ray); 0: off.
  double min_peak_margin = 0.05;
  double rival_separation_px = 1.0;
  double min_view_zncc = 0.3;  // A view below keeps its keypoint.
  // Reference patches flatter than this (std. dev. of intensity in [0, 1])
  // carry no depth information.
  double min_patch_std = 0.01;
  int num_normal_neighbours = 48;  // 3-D points whose spread gives the normal.
  // Tracks that correlate at no depth in range (below min_score, ambiguous,
  // or best at the range's end) are photometrically inconsistent, and so is a view
  // below min_view_zncc at the refined depth (occluded there, or a wrong
  // extension): deleted from the model, or kept as they are.
  bool delete_inconsistent = true;
  // Tracks whose reference patch is flat carry no photometric evidence of
  // their depth: deleted, or kept as they are.
  bool delete_flat = true;
  // Keypoints: the refined point's projections (true), or each view's own
  // measurement, the best shift of the warped patch within measure_range_px
  // of the projection (false; for poses and intrinsics that bundle adjustment
  // still refines). The refinement loop projects whenever poses are known.
  bool project_keypoints = false;
  // Without projection: false keeps every keypoint where matching and the
  // track extension put it, so the refinement only moves and deletes tracks.
  bool measure_keypoints = true;
  // A measured keypoint replaces the old one only when the warped patch
  // correlates better by at least this much at the new position (0: always).
  double min_measure_gain = 0.0;
  // A measured keypoint closer than this (original pixels) to the old one
  // leaves the old one in place (0: always replaced).
  double min_measure_move_px = 0.0;
  // Share of the move from the old keypoint to the measured one that is
  // applied (1: the measured keypoint replaces the old one).
  double measure_blend = 1.0;
  double measure_range_px = 1.0;
  double measure_step_px = 0.5;  // Grid step, then parabola fits at 1, 1/2, 1/4 of it.
  // Keypoints that keep their position instead of being measured.
  FixedKeypoints fixed_keypoints_below;
  // Images are read downscaled to this longest side (0: full size).
  int max_image_size = 1600;
  int num_threads = -1;  // -1: all cores.
  void Check() const;
};

struct RayRefinementStats {
  size_t num_tracks = 0;        // Tracks with >= 2 views.
  size_t num_refined = 0;       // Moved to the best depth.
  size_t num_flat = 0;          // Reference patch without texture.
  size_t num_low_score = 0;     // Best depth correlates below min_score.
  size_t num_ambiguous = 0;     // A rival peak within min_peak_margin.
  size_t num_at_range_end = 0;  // Best depth at the end of the range.
  size_t num_observations_moved = 0;
  size_t num_views_kept = 0;      // Views below min_view_zncc that keep their keypoint.
  size_t num_views_removed = 0;   // Views below min_view_zncc removed from their track.
  size_t num_deleted = 0;         // Tracks deleted (delete_inconsistent, delete_flat).
  double mean_movement_px = 0.0;  // Over moved observations.
  double mean_score = 0.0;        // Over refined tracks.
  double seconds = 0.0;
  std::string Report() const;  // One line for the log.
};

// What the refinement found for one track, before it touches the model.
struct RayTrackResult {
  enum class Outcome : uint8_t { kRefined, kFlat, kLowScore, kAmbiguous, kAtRangeEnd, kNoViews };
  point3D_t point_id = kInvalidPoint3DId;
  Outcome outcome = Outcome::kNoViews;
  double score = 0.0;  // Mean ZNCC at the refined depth.
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector2d> new_xy;  // Per track element; unchanged where kept.
  std::vector<size_t> uncorrelated;     // Track elements below min_view_zncc.
};

// Refines every track of >= 2 views; writes the points and keypoints into the
// model. Throws Error when the loader returns an empty image or one whose size
// differs from the camera's.
RayRefinementStats RefineTracksAlongRays(const RayRefinementOptions& options,
                                         const ImageLoader& loader, Reconstruction* reconstruction);

// The two halves of RefineTracksAlongRays, for refining blocks of tracks in
// separate processes (track_shards.h). Each track is refined against the
// model as it is, so the results of any split of the tracks, applied in
// order, change the model exactly as one call does.
// The tracks RefineTracksAlongRays refines (>= 2 views), in its order.
std::vector<point3D_t> RayRefinementTracks(const Reconstruction& reconstruction);
// Results for the given tracks, in their order; loads only the images they observe.
std::vector<RayTrackResult> RefineRayTracks(const RayRefinementOptions& options,
                                            const ImageLoader& loader,
                                            const Reconstruction& reconstruction,
                                            std::span<const point3D_t> point_ids);
// Writes results into the model (moved points and keypoints, deleted tracks
// and views as the options say); seconds is left 0. Throws Error when a
// result does not fit the model's track.
RayRefinementStats ApplyRayTrackResults(const RayRefinementOptions& options,
                                        std::span<const RayTrackResult> results,
                                        Reconstruction* reconstruction);

}  // namespace densesfm
