#pragma once
// Track refinement (paper §3.3.1) spread over independent processes: shard
// I/N matches the I-th consecutive block of the model's tracks (point ids of
// the tracks with >= 2 views, in order) and keeps the keypoints it moves in
// a chunk file; applying the chunks of all N shards to the model they were
// matched on writes exactly the keypoints RefineTracks writes, because each
// track is matched against the model as it was before any track moved.
// The ray refinement (ray_refinement.h) is split the same way: a shard
// refines its block of tracks and keeps each track's result in a chunk.

#include <cstdint>
#include <filesystem>
#include <vector>

#include <Eigen/Core>

#include "densesfm/refinement/ray_refinement.h"
#include "densesfm/refinement/track_refinement.h"
#include "densesfm/util/shard.h"

namespace densesfm {

struct RefinedTrackChunk {
  struct Move {
    image_t image_id = kInvalidImageId;
    point2D_t point2D_idx = kInvalidPoint2DIdx;
    Eigen::Vector2d xy = Eigen::Vector2d::Zero();  // The refined keypoint.
  };
  Shard shard;
  uint64_t model_fingerprint = 0;  // TrackModelFingerprint of the model it was matched on.
  std::vector<Move> moves;
  TrackRefinementStats stats;  // Of this shard's tracks.
  // Sums behind stats' means, so that merged means equal the unsharded ones.
  double movement_sum_px = 0.0;
  double confidence_sum = 0.0;
  size_t num_confident = 0;
};

// Hash of everything track matching reads: cameras, poses, tracks, keypoints.
uint64_t TrackModelFingerprint(const Reconstruction& reconstruction);

// Matches the shard's tracks (feature maps only of the images they observe).
RefinedTrackChunk MatchTrackShard(const TrackRefinementOptions& options, const ImageLoader& loader,
                                  const Reconstruction& reconstruction, const Shard& shard,
                                  const RefinementProgress& progress = {});

// Binary, versioned, checksummed; written atomically. Reading throws Error
// naming the file when it is missing, truncated or corrupt.
void WriteRefinedTrackChunk(const std::filesystem::path& path, const RefinedTrackChunk& chunk);
RefinedTrackChunk ReadRefinedTrackChunk(const std::filesystem::path& path);

// Writes the chunks' keypoints into the model. Throws Error unless they are
// shards 0..N-1 of one N, each matched on this model.
TrackRefinementStats ApplyRefinedTrackChunks(const std::vector<RefinedTrackChunk>& chunks,
                                             Reconstruction* reconstruction);

struct RayTrackChunk {
  Shard shard;
  uint64_t model_fingerprint = 0;  // TrackModelFingerprint of the model it was refined on.
  std::vector<RayTrackResult> results;
  double seconds = 0.0;
};

// Refines the shard's block of RayRefinementTracks(reconstruction).
RayTrackChunk RefineRayTrackShard(const RayRefinementOptions& options, const ImageLoader& loader,
                                  const Reconstruction& reconstruction, const Shard& shard);

// Binary, versioned, checksummed; written atomically. Reading throws Error
// naming the file when it is missing, truncated or corrupt.
void WriteRayTrackChunk(const std::filesystem::path& path, const RayTrackChunk& chunk);
RayTrackChunk ReadRayTrackChunk(const std::filesystem::path& path);

// Applies the chunks' results as RefineTracksAlongRays would (seconds: the
// shards' sum). Throws Error unless they are shards 0..N-1 of one N, each
// refined on this model.
RayRefinementStats ApplyRayTrackChunks(const RayRefinementOptions& options,
                                       std::vector<RayTrackChunk> chunks,
                                       Reconstruction* reconstruction);

}  // namespace densesfm
