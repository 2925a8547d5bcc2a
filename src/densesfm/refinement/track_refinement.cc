#include "densesfm/refinement/track_refinement.h"

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <memory>
#include <mutex>
#include <span>

#include <fmt/format.h>

#include "densesfm/sfm/triangulation.h"
#include "densesfm/util/error.h"
#include "densesfm/util/threads.h"

namespace densesfm {
namespace {

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// f / depth of each track element; <= 0 when the point is behind the camera.
std::vector<double> TrackScales(const Reconstruction& reconstruction, const Point3D& point) {
  std::vector<double> scales;
  scales.reserve(point.track.size());
  for (const TrackElement& element : point.track) {
    const Image& image = reconstruction.GetImage(element.image_id);
    const double depth = (image.cam_from_world * point.xyz).z();
    scales.push_back(depth > 0.0 ? reconstruction.CameraOf(image).MeanFocalLength() / depth : 0.0);
  }
  return scales;
}

struct TrackResult {
  std::vector<ObservationRefinement> observations;
  bool refined = false;
  size_t num_rejected_far = 0;
  size_t num_rejected_inconsistent = 0;
};

// Pixel position of xyz in the image of a track element; false if behind it.
bool ProjectInto(const Reconstruction& model, const TrackElement& element,
                 const Eigen::Vector3d& xyz, Eigen::Vector2d* xy) {
  const Image& image = model.GetImage(element.image_id);
  return model.CameraOf(image).ProjectPoint(image.cam_from_world * xyz, xy);
}

// See TrackRefinementOptions::max_track_inconsistency_px.
void ApplyConsistencyGate(const Reconstruction& model, const Point3D& point, double max_error_px,
                          TrackResult* result) {
  std::vector<ObservationRefinement>& observations = result->observations;
  std::vector<Rigid3d> poses;
  std::vector<Eigen::Vector2d> normalized;
  for (size_t k = 0; k < point.track.size(); ++k) {
    const Image& image = model.GetImage(point.track[k].image_id);
    poses.push_back(image.cam_from_world);
    normalized.push_back(model.CameraOf(image).CamFromImg(observations[k].new_xy));
  }
  Eigen::Vector3d xyz;
  const bool triangulated = TriangulateDlt(poses, normalized, &xyz);
  std::vector<bool> revert(observations.size(), false);
  bool revert_all = !triangulated;
  for (size_t k = 0; k < observations.size() && !revert_all; ++k) {
    if (observations[k].new_xy == observations[k].old_xy) continue;
    Eigen::Vector2d projected;
    revert[k] = !ProjectInto(model, point.track[k], xyz, &projected) ||
                (projected - observations[k].new_xy).norm() > max_error_px;
    revert_all = revert[k] && observations[k].is_reference;
  }
  result->refined = false;
  for (size_t k = 0; k < observations.size(); ++k) {
    ObservationRefinement& observation = observations[k];
    if (observation.new_xy == observation.old_xy) continue;
    if (revert_all || revert[k]) {
      observation.new_xy = observation.old_xy;
      observation.confidence = 0.0;
      ++result->num_rejected_inconsistent;
    } else {
      result->refined = true;
    }
  }
}

// Refinement of one track: its observations matched bag by bag
// against a reference view, in feature-map pixels (maps may be downscaled),
// gated by the distance to the point's projection and by the consistency of
// the refined track.
class TrackRefiner {
 public:
  TrackRefiner(const TrackRefinementOptions& options, const FeatureMapSet& feature_maps,
               const Reconstruction& model, point3D_t point_id, TrackResult* result)
      : options_(options), model_(model), point_(model.GetPoint3D(point_id)), result_(*result) {
    StartObservations(feature_maps, point_id);
  }

  void Run(MultiViewKernelMatcher& matcher) {
    const size_t reference = SelectReferenceElement(model_, point_);
    result_.observations[reference].is_reference = true;
    reference_ = reference;
    reference_view_ = views_[reference];
    // A kept reference is matched as if an earlier bag had moved it.
    reference_moved_ = IsFixed(reference);
    for (std::vector<size_t> bag :
         MakeTrackBags(model_, point_, reference, options_.max_bag_size)) {
      std::erase_if(bag, [this](size_t k) { return IsFixed(k); });
      if (!bag.empty()) MatchBag(matcher, bag);
    }
    if (result_.refined && options_.max_track_inconsistency_px > 0.0) {
      ApplyConsistencyGate(model_, point_, options_.max_track_inconsistency_px, &result_);
    }
  }

 private:
  // Every observation starts unmoved; views_ holds its map and map position.
  void StartObservations(const FeatureMapSet& feature_maps, point3D_t point_id) {
    result_.observations.resize(point_.track.size());
    views_.resize(point_.track.size());
    for (size_t k = 0; k < point_.track.size(); ++k) {
      const TrackElement& element = point_.track[k];
      ObservationRefinement& observation = result_.observations[k];
      observation.point3D_id = point_id;
      observation.image_id = element.image_id;
      observation.point2D_idx = element.point2D_idx;
      observation.old_xy = model_.GetImage(element.image_id).points2D.at(element.point2D_idx).xy;
      observation.new_xy = observation.old_xy;
      const auto it = feature_maps.find(element.image_id);
      const FeatureMap* map = it == feature_maps.end() ? nullptr : &it->second;
      const Eigen::Vector2d& xy = observation.old_xy;
      views_[k] = {map,
                   map == nullptr ? xy : Eigen::Vector2d(map->ToMapX(xy.x()), map->ToMapY(xy.y()))};
    }
  }

  // Back to image pixels; an unmoved position gives exactly its old xy.
  Eigen::Vector2d ToImage(size_t k, const Eigen::Vector2d& map_xy) const {
    const FeatureMap* map = views_[k].features;
    if (map_xy == views_[k].xy) return result_.observations[k].old_xy;
    if (map == nullptr) return map_xy;
    return {map->FromMapX(map_xy.x()), map->FromMapY(map_xy.y())};
  }

  // Projection gate (see max_distance_to_projection_px).
  bool NearProjection(size_t k, const Eigen::Vector2d& xy) {
    if (options_.max_distance_to_projection_px <= 0.0) return true;
    Eigen::Vector2d projected;
    if (!ProjectInto(model_, point_.track[k], point_.xyz, &projected)) return false;
    if ((projected - xy).norm() <= options_.max_distance_to_projection_px) return true;
    ++result_.num_rejected_far;
    return false;
  }

  bool IsFixed(size_t k) const {
    return IsFixedKeypoint(options_.fixed_keypoints_below, point_.track[k]);
  }

  void MatchBag(MultiViewKernelMatcher& matcher, const std::vector<size_t>& bag) {
    query_views_.clear();
    for (const size_t k : bag) query_views_.push_back(views_[k]);
    // Once a bag moved the reference, later bags match against that position.
    MultiViewMatch match = matcher.Match(reference_view_, query_views_, reference_moved_);
    if (!reference_moved_ && match.reference_xy != reference_view_.xy &&
        !NearProjection(reference_, ToImage(reference_, match.reference_xy))) {
      // The queries were matched to a reference position the gate rejects:
      // match them again to the reference as it is.
      match = matcher.Match(reference_view_, query_views_, true);
    }
    const bool accepted = AcceptQueries(bag, match);
    if (accepted && !reference_moved_) {
      reference_view_.xy = match.reference_xy;
      ObservationRefinement& reference = result_.observations[reference_];
      reference.new_xy = ToImage(reference_, match.reference_xy);
      reference.confidence = match.reference_score;
      reference_moved_ = true;
    }
    result_.refined = result_.refined || accepted;
  }

  // Moves the bag's confident queries that pass the projection gate; true if any moved.
  bool AcceptQueries(const std::vector<size_t>& bag, const MultiViewMatch& match) {
    bool accepted = false;
    for (size_t i = 0; i < bag.size(); ++i) {
      if (match.confidence[i] <= 0.0 || match.confidence[i] < options_.min_confidence) continue;
      const Eigen::Vector2d query_xy = ToImage(bag[i], match.query_xy[i]);
      if (!NearProjection(bag[i], query_xy)) continue;
      ObservationRefinement& observation = result_.observations[bag[i]];
      observation.new_xy = query_xy;
      observation.confidence = match.confidence[i];
      accepted = true;
    }
    return accepted;
  }

  const TrackRefinementOptions& options_;
  const Reconstruction& model_;
  const Point3D& point_;
  TrackResult& result_;
  std::vector<MatchView> views_;
  size_t reference_ = 0;
  MatchView reference_view_;
  bool reference_moved_ = false;
  std::vector<MatchView> query_views_;
};

// Refines chunks of tracks in parallel, one kernel matcher per thread. Tracks
// are matched against the model as it was before RefineTracks (each track
// reads only its own keypoints, so writing results back per chunk gives the
// same model as writing them all at the end).
class ChunkRefiner {
 public:
  ChunkRefiner(const TrackRefinementOptions& options, const FeatureMapSet& feature_maps,
               const Reconstruction& model, size_t num_tracks, const RefinementProgress& progress)
      : options_(options), feature_maps_(feature_maps), model_(model), num_tracks_(num_tracks),
        progress_(progress), num_threads_(ResolveThreadCount(options.num_threads)),
        matchers_(static_cast<size_t>(num_threads_)) {}

  void Refine(std::span<const point3D_t> point_ids, std::vector<TrackResult>* results) {
    results->assign(point_ids.size(), TrackResult());
    std::exception_ptr failure;
#pragma omp parallel for schedule(dynamic, 64) num_threads(num_threads_)
    for (size_t t = 0; t < point_ids.size(); ++t) {
      try {
        auto& matcher = matchers_[static_cast<size_t>(omp_get_thread_num())];
        if (!matcher) matcher = std::make_unique<MultiViewKernelMatcher>(options_.matcher);
        TrackRefiner(options_, feature_maps_, model_, point_ids[t], &(*results)[t]).Run(*matcher);
        ReportProgress();
      } catch (...) {
        const std::lock_guard<std::mutex> lock(mutex_);
        if (!failure) failure = std::current_exception();
      }
    }
    if (failure) std::rethrow_exception(failure);
  }

 private:
  void ReportProgress() {
    const size_t count = done_.fetch_add(1) + 1;
    if (progress_ && (count % 1024 == 0 || count == num_tracks_)) {
      const std::lock_guard<std::mutex> lock(mutex_);
      progress_(count, num_tracks_);
    }
  }

  const TrackRefinementOptions& options_;
  const FeatureMapSet& feature_maps_;
  const Reconstruction& model_;
  const size_t num_tracks_;
  const RefinementProgress& progress_;
  const int num_threads_;
  std::vector<std::unique_ptr<MultiViewKernelMatcher>> matchers_;
  std::atomic<size_t> done_{0};
  std::mutex mutex_;
};

// Writes refined positions back into the model and sums the statistics.
struct RefinementTotals {
  TrackRefinementStats stats;
  double movement_sum = 0.0;
  double confidence_sum = 0.0;
  size_t num_confident = 0;

  void Apply(const std::vector<TrackResult>& results, Reconstruction* reconstruction,
             std::vector<ObservationRefinement>* details) {
    for (const TrackResult& result : results) {
      stats.num_tracks_refined += result.refined ? 1 : 0;
      stats.num_rejected_far += result.num_rejected_far;
      stats.num_rejected_inconsistent += result.num_rejected_inconsistent;
      for (const ObservationRefinement& observation : result.observations) {
        ++stats.num_observations;
        if (!observation.is_reference && observation.confidence > 0.0) {
          confidence_sum += observation.confidence;
          ++num_confident;
        }
        if (observation.new_xy == observation.old_xy) continue;
        reconstruction->GetImage(observation.image_id).points2D[observation.point2D_idx].xy =
            observation.new_xy;
        ++stats.num_observations_moved;
        movement_sum += (observation.new_xy - observation.old_xy).norm();
      }
      if (details != nullptr) {
        details->insert(details->end(), result.observations.begin(), result.observations.end());
      }
    }
  }

  TrackRefinementStats Finish() const {
    TrackRefinementStats result = stats;
    if (result.num_observations_moved > 0) {
      result.mean_movement_px = movement_sum / static_cast<double>(result.num_observations_moved);
    }
    if (num_confident > 0) {
      result.mean_confidence = confidence_sum / static_cast<double>(num_confident);
    }
    return result;
  }
};

}  // namespace

void TrackRefinementOptions::Check() const {
  matcher.Check();
  features.Check();
  DENSESFM_CHECK_OPTION("track refinement", max_bag_size >= 2);
  DENSESFM_CHECK_OPTION("track refinement", min_confidence >= 0.0 && min_confidence <= 1.0);
  DENSESFM_CHECK_OPTION("track refinement", max_distance_to_projection_px >= 0.0);
  DENSESFM_CHECK_OPTION("track refinement", max_track_inconsistency_px >= 0.0);
  DENSESFM_CHECK_OPTION("track refinement", num_threads == -1 || num_threads >= 1);
}

std::string TrackRefinementStats::Report() const {
  return fmt::format(
      "refined {}/{} tracks, moved {}/{} observations by {:.3f} px on average (moves kept back: "
      "{} by the projection gate, {} by the consistency gate), mean confidence {:.3f}, features "
      "{:.2f} s, matching {:.2f} s ({:.0f} tracks/s)",
      num_tracks_refined, num_tracks, num_observations_moved, num_observations, mean_movement_px,
      num_rejected_far, num_rejected_inconsistent, mean_confidence, feature_seconds, match_seconds,
      TracksPerSecond());
}

void ForEachLoadedImage(const ImageLoader& loader, const Reconstruction& reconstruction,
                        const std::vector<image_t>& image_ids, int num_threads,
                        std::string_view what,
                        const std::function<void(size_t, const Image&, const cv::Mat&)>& use) {
  std::exception_ptr failure;
  std::mutex mutex;
#pragma omp parallel for schedule(dynamic, 1) num_threads(ResolveThreadCount(num_threads))
  for (size_t k = 0; k < image_ids.size(); ++k) {
    try {
      const Image& image = reconstruction.GetImage(image_ids[k]);
      const Camera& camera = reconstruction.CameraOf(image);
      cv::Mat pixels;
      {
        const std::lock_guard<std::mutex> lock(mutex);
        if (failure) continue;
        pixels = loader(image.image_id);
      }
      if (pixels.empty()) {
        ThrowError("{}: no image for '{}' (id {})", what, image.name, image.image_id);
      }
      if (static_cast<uint64_t>(pixels.cols) != camera.width ||
          static_cast<uint64_t>(pixels.rows) != camera.height) {
        ThrowError("{}: image '{}' is {}x{} but its camera is {}x{}", what, image.name, pixels.cols,
                   pixels.rows, camera.width, camera.height);
      }
      use(k, image, pixels);
    } catch (...) {
      const std::lock_guard<std::mutex> lock(mutex);
      if (!failure) failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
}

FeatureMapSet ComputeFeatureMaps(const FeatureMapOptions& options, const ImageLoader& loader,
                                 const Reconstruction& reconstruction, int num_threads) {
  options.Check();
  std::vector<image_t> image_ids;
  for (const auto& [image_id, image] : reconstruction.Images()) {
    if (image.NumPoints3D() > 0) image_ids.push_back(image_id);
  }
  std::vector<FeatureMap> maps(image_ids.size());
  ForEachLoadedImage(loader, reconstruction, image_ids, num_threads, "refinement",
                     [&](size_t k, const Image&, const cv::Mat& pixels) {
                       maps[k] = ComputeFeatureMap(options, pixels);
                     });
  FeatureMapSet result;
  for (size_t k = 0; k < image_ids.size(); ++k) result.emplace(image_ids[k], std::move(maps[k]));
  return result;
}

bool IsFixedKeypoint(const FixedKeypoints& fixed, const TrackElement& element) {
  if (fixed.empty()) return false;
  const auto it = fixed.find(element.image_id);
  return it != fixed.end() && element.point2D_idx < it->second;
}

size_t SelectReferenceElement(const Reconstruction& reconstruction, const Point3D& point) {
  const std::vector<double> scales = TrackScales(reconstruction, point);
  std::vector<size_t> order;
  for (size_t k = 0; k < scales.size(); ++k) {
    if (scales[k] > 0.0) order.push_back(k);
  }
  if (order.empty()) return 0;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return scales[a] < scales[b] || (scales[a] == scales[b] && a < b);
  });
  return order[(order.size() - 1) / 2];
}

std::vector<std::vector<size_t>> MakeTrackBags(const Reconstruction& reconstruction,
                                               const Point3D& point, size_t reference,
                                               int max_bag_size) {
  if (max_bag_size < 2) ThrowError("refinement: bag size {} < 2", max_bag_size);
  const std::vector<double> scales = TrackScales(reconstruction, point);
  const double reference_scale = scales.at(reference);
  auto scale_gap = [&](size_t k) {
    return scales[k] > 0.0 && reference_scale > 0.0
               ? std::abs(std::log(scales[k] / reference_scale))
               : 1e9;
  };
  std::vector<size_t> queries;
  for (size_t k = 0; k < point.track.size(); ++k) {
    if (k != reference) queries.push_back(k);
  }
  std::stable_sort(queries.begin(), queries.end(),
                   [&](size_t a, size_t b) { return scale_gap(a) < scale_gap(b); });
  std::vector<std::vector<size_t>> bags;
  const auto per_bag = static_cast<size_t>(max_bag_size - 1);
  for (size_t start = 0; start < queries.size(); start += per_bag) {
    const size_t end = std::min(queries.size(), start + per_bag);
    bags.emplace_back(queries.begin() + static_cast<std::ptrdiff_t>(start),
                      queries.begin() + static_cast<std::ptrdiff_t>(end));
  }
  return bags;
}

TrackRefinementStats RefineTracks(const TrackRefinementOptions& options,
                                  const FeatureMapSet& feature_maps, Reconstruction* reconstruction,
                                  const RefinementProgress& progress,
                                  std::vector<ObservationRefinement>* details) {
  options.Check();
  if (reconstruction == nullptr) ThrowError("refinement: no reconstruction given");
  const auto start = std::chrono::steady_clock::now();
  std::vector<point3D_t> point_ids;
  for (const auto& [point_id, point] : reconstruction->Points3D()) {
    if (point.track.size() >= 2) point_ids.push_back(point_id);
  }
  ChunkRefiner refiner(options, feature_maps, *reconstruction, point_ids.size(), progress);
  RefinementTotals totals;
  totals.stats.num_tracks = point_ids.size();
  // Chunks bound the per-observation results held at once (64 B each; 10 M
  // observations would need 640 MB).
  constexpr size_t kChunkTracks = size_t{1} << 16;
  std::vector<TrackResult> results;
  for (size_t chunk = 0; chunk < point_ids.size(); chunk += kChunkTracks) {
    const size_t chunk_end = std::min(point_ids.size(), chunk + kChunkTracks);
    refiner.Refine(std::span(point_ids).subspan(chunk, chunk_end - chunk), &results);
    totals.Apply(results, reconstruction, details);
  }
  TrackRefinementStats stats = totals.Finish();
  stats.match_seconds = SecondsSince(start);
  return stats;
}

TrackRefinementStats RefineTracks(const TrackRefinementOptions& options, const ImageLoader& loader,
                                  Reconstruction* reconstruction,
                                  const RefinementProgress& progress) {
  options.Check();
  if (reconstruction == nullptr) ThrowError("refinement: no reconstruction given");
  const auto start = std::chrono::steady_clock::now();
  const FeatureMapSet maps =
      ComputeFeatureMaps(options.features, loader, *reconstruction, options.num_threads);
  const double feature_seconds = SecondsSince(start);
  TrackRefinementStats stats = RefineTracks(options, maps, reconstruction, progress);
  stats.feature_seconds = feature_seconds;
  for (const auto& [image_id, map] : maps) stats.feature_bytes += map.MemoryBytes();
  return stats;
}

TrackRefinementStats RefineTracks(const TrackRefinementOptions& options,
                                  const std::vector<cv::Mat>& images,
                                  Reconstruction* reconstruction,
                                  const RefinementProgress& progress) {
  const ImageLoader loader = [&](image_t image_id) {
    return image_id < images.size() ? images[image_id] : cv::Mat();
  };
  return RefineTracks(options, loader, reconstruction, progress);
}

}  // namespace densesfm
