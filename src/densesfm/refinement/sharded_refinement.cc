#include "densesfm/refinement/sharded_refinement.h"

#include <cstdio>
#include <vector>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "densesfm/refinement/track_shards.h"
#include "densesfm/util/atomic_file.h"

namespace densesfm {
namespace {

namespace fs = std::filesystem;

constexpr const char* kTrackChunkExtension = ".dsfm-tracks";
constexpr const char* kRayChunkExtension = ".dsfm-rays";

// Shard indices 0..count-1 that none of the chunks holds.
template <typename Chunk>
std::vector<int> MissingShards(const std::vector<Chunk>& chunks, int count) {
  std::vector<bool> present(static_cast<size_t>(count), false);
  for (const Chunk& chunk : chunks) {
    if (chunk.shard.count == count) present[static_cast<size_t>(chunk.shard.index)] = true;
  }
  std::vector<int> missing;
  for (int i = 0; i < count; ++i) {
    if (!present[static_cast<size_t>(i)]) missing.push_back(i);
  }
  return missing;
}

}  // namespace

ShardedStep FirstIterationShardedStep(const IterativeRefinementOptions& options) {
  if (options.num_iterations < 1) return ShardedStep::kNone;
  if (options.refine_tracks) return ShardedStep::kTrackMatching;
  if (options.ray_refinement && !options.photometric_polish) return ShardedStep::kRayRefinement;
  return ShardedStep::kNone;
}

TrackShardResult WriteTrackShard(const IterativeRefinementOptions& options,
                                 const ImageLoader& loader, const Reconstruction& model,
                                 const Shard& shard, const fs::path& chunk_dir) {
  TrackShardResult result;
  const ShardedStep step = FirstIterationShardedStep(options);
  if (step == ShardedStep::kNone) {
    result.report = "nothing to split (the refinement runs whole when the shards are merged)";
    return result;
  }
  const bool rays = step == ShardedStep::kRayRefinement;
  result.chunk = chunk_dir / fmt::format("shard-{}-of-{}{}", shard.index, shard.count,
                                         rays ? kRayChunkExtension : kTrackChunkExtension);
  if (fs::exists(result.chunk)) {
    result.reused = true;
    result.report = "finished in a previous run";
    return result;
  }
  CreateDirectories(chunk_dir);
  if (rays) {
    const RayTrackChunk chunk =
        RefineRayTrackShard(options.RayRefinementInLoop(), loader, model, shard);
    WriteRayTrackChunk(result.chunk, chunk);
    result.report =
        fmt::format("ray refinement of {} tracks in {:.2f} s", chunk.results.size(), chunk.seconds);
    return result;
  }
  const RefinedTrackChunk chunk =
      MatchTrackShard(options.RefinementForIteration(0), loader, model, shard);
  WriteRefinedTrackChunk(result.chunk, chunk);
  result.report = chunk.stats.Report();
  return result;
}

int WriteResumableChunks(const IterativeRefinementOptions& options, const ImageLoader& loader,
                         const Reconstruction& model, const fs::path& chunk_dir,
                         size_t chunk_tracks) {
  if (FirstIterationShardedStep(options) == ShardedStep::kNone || chunk_tracks == 0) return 0;
  size_t num_tracks = 0;
  for (const auto& [id, point] : model.Points3D()) num_tracks += point.track.size() >= 2 ? 1 : 0;
  if (num_tracks <= chunk_tracks) return 0;
  const int count = static_cast<int>((num_tracks + chunk_tracks - 1) / chunk_tracks);
  // Chunks of another split (shard tasks of a cluster run) are used as they are.
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(chunk_dir, ec)) {
    const std::string name = entry.path().filename().string();
    int index = 0, of = 0;
    if (std::sscanf(name.c_str(), "shard-%d-of-%d", &index, &of) == 2 && of != count) return 0;
  }
  for (int i = 0; i < count; ++i) {
    const Shard shard{i, count};
    const TrackShardResult result = WriteTrackShard(options, loader, model, shard, chunk_dir);
    spdlog::info("refinement chunk {}: {}", shard.ToString(), result.report);
  }
  return count;
}

TrackSteps TrackStepsFromChunks(const IterativeRefinementOptions& options,
                                const fs::path& chunk_dir, const ImageLoader& loader,
                                int* num_shards) {
  *num_shards = 0;
  std::vector<RefinedTrackChunk> track_chunks;
  std::vector<RayTrackChunk> ray_chunks;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(chunk_dir, ec)) {
    if (entry.path().extension() == kTrackChunkExtension) {
      track_chunks.push_back(ReadRefinedTrackChunk(entry.path()));
    } else if (entry.path().extension() == kRayChunkExtension) {
      ray_chunks.push_back(ReadRayTrackChunk(entry.path()));
    }
  }
  const ShardedStep step = FirstIterationShardedStep(options);
  const auto refuse = [&](const char* kind) {
    ThrowError(
        "{}: chunks of the {}, which this refinement does not split (its options differ "
        "from the shards')",
        chunk_dir.string(), kind);
  };
  if (!track_chunks.empty() && step != ShardedStep::kTrackMatching) refuse("kernelized matcher");
  if (!ray_chunks.empty() && step != ShardedStep::kRayRefinement) refuse("ray refinement");
  TrackSteps steps;
  if (!track_chunks.empty()) {
    *num_shards = track_chunks.front().shard.count;
    steps.match_tracks = [chunks = std::move(track_chunks), loader, count = *num_shards](
                             const TrackRefinementOptions& refinement,
                             Reconstruction* target) mutable {
      for (const int i : MissingShards(chunks, count)) {
        spdlog::info("track shard {}/{} not stored, matched here", i, count);
        chunks.push_back(MatchTrackShard(refinement, loader, *target, Shard{i, count}));
      }
      return ApplyRefinedTrackChunks(chunks, target);
    };
  } else if (!ray_chunks.empty()) {
    *num_shards = ray_chunks.front().shard.count;
    steps.refine_rays = [chunks = std::move(ray_chunks), loader, count = *num_shards](
                            const RayRefinementOptions& ray, Reconstruction* target) mutable {
      for (const int i : MissingShards(chunks, count)) {
        spdlog::info("track shard {}/{} not stored, refined here", i, count);
        chunks.push_back(RefineRayTrackShard(ray, loader, *target, Shard{i, count}));
      }
      return ApplyRayTrackChunks(ray, std::move(chunks), target);
    };
  }
  return steps;
}

}  // namespace densesfm
