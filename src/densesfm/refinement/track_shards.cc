#include "densesfm/refinement/track_shards.h"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <iterator>
#include <span>

#include <fmt/format.h>

#include "densesfm/io/binary_stream.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

constexpr char kTrackMagic[8] = {'D', 'S', 'F', 'M', 'T', 'R', 'K', 'S'};
constexpr char kRayMagic[8] = {'D', 'S', 'F', 'M', 'R', 'A', 'Y', 'S'};
constexpr uint32_t kVersion = 1;

class Fnv1a {
 public:
  void Add(const void* data, size_t size) {
    const auto* bytes = static_cast<const unsigned char*>(data);
    for (size_t i = 0; i < size; ++i) {
      hash_ ^= bytes[i];
      hash_ *= 1099511628211ull;
    }
  }
  template <typename T>
  void Add(const T& value) {
    Add(&value, sizeof(T));
  }
  uint64_t hash() const { return hash_; }

 private:
  uint64_t hash_ = 1469598103934665603ull;
};

// A chunk file: magic, version, shard, model fingerprint, the body, then a
// checksum of all before it.
io_detail::BinaryWriter BeginChunk(const char (&magic)[8], const Shard& shard,
                                   uint64_t fingerprint) {
  io_detail::BinaryWriter out;
  out.buffer().append(magic, sizeof(magic));
  out.Write<uint32_t>(kVersion);
  out.Write<uint32_t>(static_cast<uint32_t>(shard.index));
  out.Write<uint32_t>(static_cast<uint32_t>(shard.count));
  out.Write<uint64_t>(fingerprint);
  return out;
}

void FinishChunk(const std::filesystem::path& path, io_detail::BinaryWriter* out) {
  Fnv1a h;
  h.Add(out->buffer().data(), out->buffer().size());
  out->Write<uint64_t>(h.hash());
  WriteFileAtomically(path, out->buffer());
}

// Checks magic, checksum and version; reads the shard and fingerprint and
// leaves the reader at the body.
io_detail::BinaryReader OpenChunk(const std::filesystem::path& path, const char (&magic)[8],
                                  const char* kind, Shard* shard, uint64_t* fingerprint) {
  std::string data = io_detail::ReadBinaryFile(path);
  if (data.size() < sizeof(magic) + sizeof(uint64_t) ||
      std::memcmp(data.data(), magic, sizeof(magic)) != 0) {
    ThrowError("{}: not a densesfm {} chunk", path.string(), kind);
  }
  Fnv1a h;
  h.Add(data.data(), data.size() - sizeof(uint64_t));
  uint64_t checksum;
  std::memcpy(&checksum, data.data() + data.size() - sizeof(uint64_t), sizeof(uint64_t));
  if (checksum != h.hash()) ThrowError("{}: corrupt {} chunk (checksum)", path.string(), kind);
  data.resize(data.size() - sizeof(uint64_t));
  io_detail::BinaryReader in(std::move(data), path);
  in.Skip(sizeof(magic), "magic");
  const uint32_t version = in.Read<uint32_t>("version");
  if (version != kVersion) {
    ThrowError("{}: unsupported {} chunk version {}", path.string(), kind, version);
  }
  shard->index = static_cast<int>(in.Read<uint32_t>("shard index"));
  shard->count = static_cast<int>(in.Read<uint32_t>("shard count"));
  if (shard->count < 1 || shard->index >= shard->count) {
    ThrowError("{}: corrupt {} chunk (shard {})", path.string(), kind, shard->ToString());
  }
  *fingerprint = in.Read<uint64_t>("model fingerprint");
  return in;
}

// Throws Error unless the chunks are shards 0..N-1 of one N, each made on
// the model with this fingerprint.
template <typename Chunk>
void CheckChunkSet(const std::vector<Chunk>& chunks, uint64_t fingerprint) {
  if (chunks.empty()) ThrowError("refinement: no refined-track chunks given");
  const int count = chunks.front().shard.count;
  std::vector<bool> seen(static_cast<size_t>(count), false);
  for (const Chunk& chunk : chunks) {
    if (chunk.shard.count != count) {
      ThrowError("refinement: chunks of {} and of {} shards mixed", count, chunk.shard.count);
    }
    if (seen[static_cast<size_t>(chunk.shard.index)]) {
      ThrowError("refinement: shard {} given twice", chunk.shard.ToString());
    }
    seen[static_cast<size_t>(chunk.shard.index)] = true;
    if (chunk.model_fingerprint != fingerprint) {
      ThrowError("refinement: shard {} was matched on another model", chunk.shard.ToString());
    }
  }
  const auto missing = std::find(seen.begin(), seen.end(), false);
  if (missing != seen.end()) {
    ThrowError("refinement: shard {}/{} is missing", missing - seen.begin(), count);
  }
}

}  // namespace

uint64_t TrackModelFingerprint(const Reconstruction& reconstruction) {
  Fnv1a h;
  for (const auto& [id, camera] : reconstruction.Cameras()) {
    h.Add(id);
    for (const double p : camera.params) h.Add(p);
  }
  for (const auto& [id, image] : reconstruction.Images()) {
    h.Add(id);
    h.Add(image.camera_id);
    h.Add(image.cam_from_world.rotation.coeffs().data(), 4 * sizeof(double));
    h.Add(image.cam_from_world.translation.data(), 3 * sizeof(double));
  }
  for (const auto& [id, point] : reconstruction.Points3D()) {
    h.Add(id);
    h.Add(point.xyz.data(), 3 * sizeof(double));
    for (const TrackElement& element : point.track) {
      h.Add(element.image_id);
      h.Add(element.point2D_idx);
      h.Add(reconstruction.GetImage(element.image_id).points2D.at(element.point2D_idx).xy.data(),
            2 * sizeof(double));
    }
  }
  return h.hash();
}

RefinedTrackChunk MatchTrackShard(const TrackRefinementOptions& options, const ImageLoader& loader,
                                  const Reconstruction& reconstruction, const Shard& shard,
                                  const RefinementProgress& progress) {
  std::vector<point3D_t> point_ids;
  for (const auto& [point_id, point] : reconstruction.Points3D()) {
    if (point.track.size() >= 2) point_ids.push_back(point_id);
  }
  const auto [begin, end] = shard.Range(point_ids.size());
  // The shard's tracks alone: matching a track reads only its own point,
  // keypoints and views, so the result per track is the unsharded one, and
  // feature maps are computed only for the images these tracks observe.
  Reconstruction part = reconstruction;
  for (size_t k = 0; k < point_ids.size(); ++k) {
    if (k < begin || k >= end) part.DeletePoint3D(point_ids[k]);
  }
  for (const auto& [point_id, point] : reconstruction.Points3D()) {
    if (point.track.size() < 2) part.DeletePoint3D(point_id);
  }
  RefinedTrackChunk chunk;
  chunk.shard = shard;
  chunk.model_fingerprint = TrackModelFingerprint(reconstruction);
  std::vector<ObservationRefinement> details;
  const auto start = std::chrono::steady_clock::now();
  const FeatureMapSet maps =
      ComputeFeatureMaps(options.features, loader, part, options.num_threads);
  chunk.stats = RefineTracks(options, maps, &part, progress, &details);
  chunk.stats.feature_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() -
      chunk.stats.match_seconds;
  for (const auto& [image_id, map] : maps) chunk.stats.feature_bytes += map.MemoryBytes();
  for (const ObservationRefinement& observation : details) {
    if (!observation.is_reference && observation.confidence > 0.0) {
      chunk.confidence_sum += observation.confidence;
      ++chunk.num_confident;
    }
    if (observation.new_xy == observation.old_xy) continue;
    chunk.moves.push_back({observation.image_id, observation.point2D_idx, observation.new_xy});
    chunk.movement_sum_px += (observation.new_xy - observation.old_xy).norm();
  }
  return chunk;
}

void WriteRefinedTrackChunk(const std::filesystem::path& path, const RefinedTrackChunk& chunk) {
  io_detail::BinaryWriter out = BeginChunk(kTrackMagic, chunk.shard, chunk.model_fingerprint);
  const TrackRefinementStats& s = chunk.stats;
  for (const size_t n :
       {s.num_tracks, s.num_rejected_far, s.num_rejected_inconsistent, s.num_tracks_refined,
        s.num_observations, s.num_observations_moved, s.feature_bytes, chunk.num_confident}) {
    out.Write<uint64_t>(n);
  }
  for (const double x :
       {s.feature_seconds, s.match_seconds, chunk.movement_sum_px, chunk.confidence_sum}) {
    out.Write<double>(x);
  }
  out.Write<uint64_t>(chunk.moves.size());
  for (const RefinedTrackChunk::Move& move : chunk.moves) {
    out.Write<uint32_t>(move.image_id);
    out.Write<uint32_t>(move.point2D_idx);
    out.Write<double>(move.xy.x());
    out.Write<double>(move.xy.y());
  }
  FinishChunk(path, &out);
}

RefinedTrackChunk ReadRefinedTrackChunk(const std::filesystem::path& path) {
  RefinedTrackChunk chunk;
  io_detail::BinaryReader in =
      OpenChunk(path, kTrackMagic, "refined-track", &chunk.shard, &chunk.model_fingerprint);
  TrackRefinementStats& s = chunk.stats;
  for (size_t* n :
       {&s.num_tracks, &s.num_rejected_far, &s.num_rejected_inconsistent, &s.num_tracks_refined,
        &s.num_observations, &s.num_observations_moved, &s.feature_bytes, &chunk.num_confident}) {
    *n = in.Read<uint64_t>("statistics");
  }
  for (double* x :
       {&s.feature_seconds, &s.match_seconds, &chunk.movement_sum_px, &chunk.confidence_sum}) {
    *x = in.Read<double>("statistics");
  }
  chunk.moves.resize(in.ReadCount(24, "moved keypoints"));
  for (RefinedTrackChunk::Move& move : chunk.moves) {
    move.image_id = in.Read<uint32_t>("image id");
    move.point2D_idx = in.Read<uint32_t>("keypoint index");
    move.xy.x() = in.Read<double>("keypoint");
    move.xy.y() = in.Read<double>("keypoint");
  }
  in.ExpectEnd();
  return chunk;
}

TrackRefinementStats ApplyRefinedTrackChunks(const std::vector<RefinedTrackChunk>& chunks,
                                             Reconstruction* reconstruction) {
  if (reconstruction == nullptr) ThrowError("refinement: no reconstruction given");
  CheckChunkSet(chunks, TrackModelFingerprint(*reconstruction));
  TrackRefinementStats stats;
  double movement_sum = 0.0, confidence_sum = 0.0;
  size_t num_confident = 0;
  for (const RefinedTrackChunk& chunk : chunks) {
    for (const RefinedTrackChunk::Move& move : chunk.moves) {
      Image& image = reconstruction->GetImage(move.image_id);
      if (move.point2D_idx >= image.points2D.size()) {
        ThrowError("refinement: shard {} moves keypoint {} of image {}, which has {}",
                   chunk.shard.ToString(), move.point2D_idx, move.image_id, image.points2D.size());
      }
      image.points2D[move.point2D_idx].xy = move.xy;
    }
    const TrackRefinementStats& s = chunk.stats;
    stats.num_tracks += s.num_tracks;
    stats.num_rejected_far += s.num_rejected_far;
    stats.num_rejected_inconsistent += s.num_rejected_inconsistent;
    stats.num_tracks_refined += s.num_tracks_refined;
    stats.num_observations += s.num_observations;
    stats.num_observations_moved += s.num_observations_moved;
    stats.feature_bytes = std::max(stats.feature_bytes, s.feature_bytes);
    stats.feature_seconds += s.feature_seconds;
    stats.match_seconds += s.match_seconds;
    movement_sum += chunk.movement_sum_px;
    confidence_sum += chunk.confidence_sum;
    num_confident += chunk.num_confident;
  }
  if (stats.num_observations_moved > 0) {
    stats.mean_movement_px = movement_sum / static_cast<double>(stats.num_observations_moved);
  }
  if (num_confident > 0)
    stats.mean_confidence = confidence_sum / static_cast<double>(num_confident);
  return stats;
}

RayTrackChunk RefineRayTrackShard(const RayRefinementOptions& options, const ImageLoader& loader,
                                  const Reconstruction& reconstruction, const Shard& shard) {
  const auto start = std::chrono::steady_clock::now();
  const std::vector<point3D_t> point_ids = RayRefinementTracks(reconstruction);
  const auto [begin, end] = shard.Range(point_ids.size());
  RayTrackChunk chunk;
  chunk.shard = shard;
  chunk.model_fingerprint = TrackModelFingerprint(reconstruction);
  chunk.results =
      RefineRayTracks(options, loader, reconstruction,
                      std::span<const point3D_t>(point_ids).subspan(begin, end - begin));
  chunk.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return chunk;
}

void WriteRayTrackChunk(const std::filesystem::path& path, const RayTrackChunk& chunk) {
  io_detail::BinaryWriter out = BeginChunk(kRayMagic, chunk.shard, chunk.model_fingerprint);
  out.Write<double>(chunk.seconds);
  out.Write<uint64_t>(chunk.results.size());
  for (const RayTrackResult& result : chunk.results) {
    out.Write<uint64_t>(result.point_id);
    out.Write<uint8_t>(static_cast<uint8_t>(result.outcome));
    out.Write<double>(result.score);
    for (int i = 0; i < 3; ++i) out.Write<double>(result.xyz[i]);
    out.Write<uint64_t>(result.new_xy.size());
    for (const Eigen::Vector2d& xy : result.new_xy) {
      out.Write<double>(xy.x());
      out.Write<double>(xy.y());
    }
    out.Write<uint64_t>(result.uncorrelated.size());
    for (const size_t k : result.uncorrelated) out.Write<uint32_t>(static_cast<uint32_t>(k));
  }
  FinishChunk(path, &out);
}

RayTrackChunk ReadRayTrackChunk(const std::filesystem::path& path) {
  RayTrackChunk chunk;
  io_detail::BinaryReader in =
      OpenChunk(path, kRayMagic, "ray-refinement", &chunk.shard, &chunk.model_fingerprint);
  chunk.seconds = in.Read<double>("seconds");
  // A result is at least id, outcome, score, point and two counts.
  chunk.results.resize(in.ReadCount(8 + 1 + 8 + 24 + 8 + 8, "track results"));
  for (RayTrackResult& result : chunk.results) {
    result.point_id = in.Read<uint64_t>("point id");
    const auto outcome = in.Read<uint8_t>("outcome");
    if (outcome > static_cast<uint8_t>(RayTrackResult::Outcome::kNoViews)) {
      ThrowError("{}: corrupt ray-refinement chunk (outcome {})", path.string(), outcome);
    }
    result.outcome = static_cast<RayTrackResult::Outcome>(outcome);
    result.score = in.Read<double>("score");
    for (int i = 0; i < 3; ++i) result.xyz[i] = in.Read<double>("point");
    result.new_xy.resize(in.ReadCount(16, "keypoints"));
    for (Eigen::Vector2d& xy : result.new_xy) {
      xy.x() = in.Read<double>("keypoint");
      xy.y() = in.Read<double>("keypoint");
    }
    result.uncorrelated.resize(in.ReadCount(4, "views"));
    for (size_t& k : result.uncorrelated) k = in.Read<uint32_t>("view");
  }
  in.ExpectEnd();
  return chunk;
}

RayRefinementStats ApplyRayTrackChunks(const RayRefinementOptions& options,
                                       std::vector<RayTrackChunk> chunks,
                                       Reconstruction* reconstruction) {
  if (reconstruction == nullptr) ThrowError("refinement: no reconstruction given");
  CheckChunkSet(chunks, TrackModelFingerprint(*reconstruction));
  // Shard order is track order, which the unsharded refinement applies in.
  std::sort(chunks.begin(), chunks.end(), [](const RayTrackChunk& a, const RayTrackChunk& b) {
    return a.shard.index < b.shard.index;
  });
  std::vector<RayTrackResult> results;
  double seconds = 0.0;
  for (RayTrackChunk& chunk : chunks) {
    std::move(chunk.results.begin(), chunk.results.end(), std::back_inserter(results));
    seconds += chunk.seconds;
  }
  RayRefinementStats stats = ApplyRayTrackResults(options, results, reconstruction);
  stats.seconds = seconds;
  return stats;
}

}  // namespace densesfm
