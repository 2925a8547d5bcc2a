#pragma once
// One refinement iteration spread over processes (paper §3.3; docs/CLUSTER.md):
// each shard I/N refines the I-th block of the tracks of the iteration's input
// model into a chunk file in a folder the processes share; a last process
// reads the chunks into the iteration's per-track step (TrackSteps), refines
// the shards still missing itself, and runs re-triangulation and bundle
// adjustment. The split step is the kernelized matcher when it is on, else
// the ray refinement when it runs on the input model (no photometric polish
// before it); the model is the one the unsplit iteration makes.

#include <filesystem>
#include <string>

#include "densesfm/refinement/refinement_loop.h"
#include "densesfm/util/shard.h"

namespace densesfm {

enum class ShardedStep { kNone, kTrackMatching, kRayRefinement };

// The step shards split in the first iteration of these options.
ShardedStep FirstIterationShardedStep(const IterativeRefinementOptions& options);

struct TrackShardResult {
  std::filesystem::path chunk;  // Empty when the iteration has no step to split.
  bool reused = false;          // The chunk was there from an earlier run.
  std::string report;           // One line for the log.
};

// Refines shard `shard` of the first iteration of `options` on `model` into
// chunk_dir (created); a chunk already there is kept.
TrackShardResult WriteTrackShard(const IterativeRefinementOptions& options,
                                 const ImageLoader& loader, const Reconstruction& model,
                                 const Shard& shard, const std::filesystem::path& chunk_dir);

// A refinement in one process keeps its work in chunk files as it goes once
// it has more tracks than this, so that a run resumed after a kill repeats
// at most one chunk; smaller models refine in one piece (each chunk loads
// the images of its tracks again).
constexpr size_t kResumableChunkTracks = 400'000;

// For a refinement of the first iteration of `options` in this process:
// when its split step has more than chunk_tracks tracks and chunk_dir holds
// no chunk of another split, refines ceil(tracks / chunk_tracks) chunks into
// chunk_dir, skipping those already there (from a killed run). Returns the
// number of chunks, 0 when the refinement runs in one piece.
int WriteResumableChunks(const IterativeRefinementOptions& options, const ImageLoader& loader,
                         const Reconstruction& model, const std::filesystem::path& chunk_dir,
                         size_t chunk_tracks = kResumableChunkTracks);

// The per-track step of the first iteration of `options` from the chunks in
// chunk_dir; shards without a chunk are refined when the step runs. Empty
// steps (the iteration runs as usual) when the folder holds no chunk;
// *num_shards is then 0. Throws Error naming the folder when its chunks are
// of a step these options do not split.
TrackSteps TrackStepsFromChunks(const IterativeRefinementOptions& options,
                                const std::filesystem::path& chunk_dir, const ImageLoader& loader,
                                int* num_shards);

}  // namespace densesfm
