#pragma once
// Multi-view track refinement (paper §3.3.1): every track of a model is
// matched by the kernelized matcher in bags of at most 16 views around a
// reference view chosen by the DFSfM median-scale policy, and the refined
// keypoints are written back into the model's Point2D::xy.

#include <cstddef>
#include <functional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "densesfm/refinement/feature_map.h"
#include "densesfm/refinement/kernel_matcher.h"
#include "densesfm/scene/reconstruction.h"

namespace densesfm {

// Per image, the bound below which its keypoint indices stay where they are
// (the initial SfM's sub-pixel matches; IterativeRefinementOptions::
// keep_matched_keypoints). Set by the caller, not from JSON.
using FixedKeypoints = std::unordered_map<image_t, point2D_t>;
bool IsFixedKeypoint(const FixedKeypoints& fixed, const TrackElement& element);

struct TrackRefinementOptions {
  KernelMatcherOptions matcher;
  FeatureMapOptions features;
  int max_bag_size = 16;  // Views per matching call, the reference included.
  // Query observations matched with a lower confidence keep their xy.
  double min_confidence = 0.0;
  // A refined position (query or reference) farther than this from the
  // projection of the track's current 3D point keeps its previous xy (0: no
  // limit). After SfM the model already places each keypoint within about a
  // pixel; the training-free features, on weak texture and across wide view
  // changes, can land anywhere in the search window (measured on
  // templeSparseRing: median 2.2 px moves of correct matches), and those
  // moves would then drive bundle adjustment. Loose, because a moved
  // reference shifts the queries' targets too.
  double max_distance_to_projection_px = 4.0;
  // Consistency gate: the track is re-triangulated from its refined
  // keypoints; a moved keypoint that reprojects farther than this keeps its
  // previous xy, and all do when the reference is among them (0: off).
  // Correct refinements agree on one 3D point; feature mismatches do not.
  double max_track_inconsistency_px = 1.5;
  int num_threads = -1;  // -1: all cores.
  // Keypoints that keep their position (a kept reference is matched as fixed).
  FixedKeypoints fixed_keypoints_below;

  void Check() const;
};

struct TrackRefinementStats {
  size_t num_tracks = 0;                 // Tracks with >= 2 observations.
  size_t num_rejected_far = 0;           // Refined positions kept back by the projection gate.
  size_t num_rejected_inconsistent = 0;  // Moves undone by the consistency gate.
  size_t num_tracks_refined = 0;         // Tracks with at least one accepted query.
  size_t num_observations = 0;           // Observations of those tracks.
  size_t num_observations_moved = 0;
  double mean_movement_px = 0.0;  // Over moved observations.
  double mean_confidence = 0.0;   // Over matched query observations.
  double feature_seconds = 0.0;   // Computing feature maps (0 if given).
  size_t feature_bytes = 0;       // Memory of those maps (0 if given).
  double match_seconds = 0.0;     // Matching and writing back.

  double TracksPerSecond() const {
    return match_seconds > 0.0 ? static_cast<double>(num_tracks) / match_seconds : 0.0;
  }
  std::string Report() const;  // One line for the log.
};

// Per observation, for callers that want more than the statistics.
struct ObservationRefinement {
  point3D_t point3D_id = kInvalidPoint3DId;
  image_t image_id = kInvalidImageId;
  point2D_t point2D_idx = kInvalidPoint2DIdx;
  Eigen::Vector2d old_xy = Eigen::Vector2d::Zero();
  Eigen::Vector2d new_xy = Eigen::Vector2d::Zero();
  double confidence = 0.0;  // The bag's summed score for the reference.
  bool is_reference = false;
};

// Returns the image (any type ComputeFeatureMap accepts) of a model image.
// Called from one thread at a time.
using ImageLoader = std::function<cv::Mat(image_t)>;
using RefinementProgress = std::function<void(size_t done, size_t total)>;
using FeatureMapSet = std::unordered_map<image_t, FeatureMap>;

// Loads image_ids[k] (the loader called one at a time) and calls
// use(k, image, pixels) for each, in parallel. Throws Error starting with
// `what` when the loader returns an empty image or one whose size differs from
// the camera's; the first failure of any call is rethrown.
void ForEachLoadedImage(const ImageLoader& loader, const Reconstruction& reconstruction,
                        const std::vector<image_t>& image_ids, int num_threads,
                        std::string_view what,
                        const std::function<void(size_t, const Image&, const cv::Mat&)>& use);

// Feature maps of every image that observes a 3D point, in parallel. Throws
// Error when the loader returns an empty image or one whose size differs from
// the camera's.
FeatureMapSet ComputeFeatureMaps(const FeatureMapOptions& options, const ImageLoader& loader,
                                 const Reconstruction& reconstruction, int num_threads = -1);

// Index into point.track of the reference view: the median of the scales
// f / depth over the track (DFSfM's "midium_scale"); observations behind the
// camera are ignored.
size_t SelectReferenceElement(const Reconstruction& reconstruction, const Point3D& point);

// Indices into point.track of the queries of each bag, at most
// max_bag_size - 1 per bag, the views closest in scale to the reference first.
std::vector<std::vector<size_t>> MakeTrackBags(const Reconstruction& reconstruction,
                                               const Point3D& point, size_t reference,
                                               int max_bag_size);

// Refines every track and writes the new xy into the model. `details`, when
// given, receives one entry per observation of each track (any order).
TrackRefinementStats RefineTracks(const TrackRefinementOptions& options,
                                  const FeatureMapSet& feature_maps, Reconstruction* reconstruction,
                                  const RefinementProgress& progress = {},
                                  std::vector<ObservationRefinement>* details = nullptr);
TrackRefinementStats RefineTracks(const TrackRefinementOptions& options, const ImageLoader& loader,
                                  Reconstruction* reconstruction,
                                  const RefinementProgress& progress = {});
// images[image_id] is the image of that id (the vector may have gaps for ids
// without observations).
TrackRefinementStats RefineTracks(const TrackRefinementOptions& options,
                                  const std::vector<cv::Mat>& images,
                                  Reconstruction* reconstruction,
                                  const RefinementProgress& progress = {});

}  // namespace densesfm
