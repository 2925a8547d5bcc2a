#pragma once
// Tracks from pairwise matches: union-find over observations (image,
// keypoint), then components that hold two keypoints of one image are split
// so every track has at most one observation per image.

#include <map>
#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/types.h"

namespace densesfm {

// Keypoints of one image, in pixels (COLMAP convention).
using KeypointMap = std::map<image_t, std::vector<Eigen::Vector2d>>;

// Matches of one image pair as keypoint indices.
struct ImagePairMatches {
  image_t image_id1 = kInvalidImageId;
  image_t image_id2 = kInvalidImageId;
  std::vector<std::pair<point2D_t, point2D_t>> matches;
};

// Matches of one image pair as pixel coordinates (e.g. dense matcher output).
struct CoordinateMatch {
  Eigen::Vector2d xy1;
  Eigen::Vector2d xy2;
};
struct ImagePairCoordinateMatches {
  image_t image_id1 = kInvalidImageId;
  image_t image_id2 = kInvalidImageId;
  std::vector<CoordinateMatch> matches;
};

struct TrackObservation {
  image_t image_id = kInvalidImageId;
  point2D_t keypoint_idx = kInvalidPoint2DIdx;  // Into the image's keypoints.
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();
};
using Track = std::vector<TrackObservation>;

struct TrackBuilderOptions {
  int min_track_length = 2;
  void Check() const;
};

struct TrackBuilderResult {
  std::vector<Track> tracks;    // Observations sorted by image id.
  KeypointMap keypoints;        // Deduplicated keypoints (coordinate input only).
  size_t num_matches = 0;       // Matches read.
  size_t num_self_matches = 0;  // Ignored: a keypoint matched to itself or within one image.
  size_t num_components = 0;    // Connected components with >= 2 observations.
  size_t num_conflicting_components = 0;  // Components with two keypoints in one image.
  size_t num_tracks_from_splits = 0;      // Tracks produced by splitting those.
  size_t num_dropped_observations = 0;    // Left alone after splitting or in short tracks.
};

// Matches refer to `keypoints`; an index out of range throws Error.
TrackBuilderResult BuildTracks(const TrackBuilderOptions& options, const KeypointMap& keypoints,
                               const std::vector<ImagePairMatches>& pairs);

// Keypoints are made per image by deduplicating exact coordinates, so the
// same pixel matched in different pairs is one observation.
TrackBuilderResult BuildTracksFromCoordinates(const TrackBuilderOptions& options,
                                              const std::vector<ImagePairCoordinateMatches>& pairs);

// Keeps at most max_tracks tracks, the longest first; among tracks of one
// length a fixed hash of each track's first observation decides, so the kept
// ones spread evenly over the images. The kept tracks stay in their order.
// Returns how many were removed (0 when max_tracks is 0 or not exceeded).
size_t KeepLongestTracks(size_t max_tracks, std::vector<Track>* tracks);

}  // namespace densesfm
