#include "densesfm/refinement/track_refinement.h"

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <exception>
#include <memory>
#include <mutex>

#include <fmt/format.h>

#include "densesfm/sfm/triangulation.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

int ThreadCount(int num_threads) { return num_threads > 0 ? num_threads : omp_get_max_threads(); }

// f / depth of each track element; <= 0 when the point is behind the camera.
std::vector<double> TrackScales(const Reconstruction& reconstruction, const Point3D& point) {
  std::vector<double> scales;
  scales.reserve(point.track.size());
  for (const TrackElement& element : point.track) {
    const Image& image = reconstruction.GetImage(element.image_id);
    const double depth = (image.cam_from_world * point.xyz).z();
    scales.push_back(depth > 0.0 ? reconstruction.CameraOf(image).MeanFocalLength() / depth
                                 : 0.0);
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
      num_rejected_far, num_rejected_inconsistent, mean_confidence, feature_seconds,
      match_seconds, TracksPerSecond());
}

void ForEachLoadedImage(const ImageLoader& loader, const Reconstruction& reconstruction,
                        const std::vector<image_t>& image_ids, int num_threads,
                        std::string_view what,
                        const std::function<void(size_t, const Image&, const cv::Mat&)>& use) {
  std::exception_ptr failure;
  std::mutex mutex;
#pragma omp parallel for schedule(dynamic, 1) num_threads(ThreadCount(num_threads))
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
        ThrowError("{}: image '{}' is {}x{} but its camera is {}x{}", what, image.name,
                   pixels.cols, pixels.rows, camera.width, camera.height);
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
                                  const FeatureMapSet& feature_maps,
                                  Reconstruction* reconstruction,
                                  const RefinementProgress& progress,
                                  std::vector<ObservationRefinement>* details) {
  options.Check();
  if (reconstruction == nullptr) ThrowError("refinement: no reconstruction given");
  const auto start = std::chrono::steady_clock::now();
  std::vector<point3D_t> point_ids;
  for (const auto& [point_id, point] : reconstruction->Points3D()) {
    if (point.track.size() >= 2) point_ids.push_back(point_id);
  }

  const int num_threads = ThreadCount(options.num_threads);
  std::vector<std::unique_ptr<MultiViewKernelMatcher>> matchers(static_cast<size_t>(num_threads));
  std::atomic<size_t> done{0};
  std::mutex progress_mutex;
  std::exception_ptr failure;
  const Reconstruction& model = *reconstruction;
  auto find_map = [&](image_t image_id) -> const FeatureMap* {
    const auto it = feature_maps.find(image_id);
    return it == feature_maps.end() ? nullptr : &it->second;
  };
  // Matches one track against the model as it was before this call (each
  // track reads only its own keypoints, so writing results back per chunk
  // gives the same model as writing them all at the end).
  const auto refine_track = [&](point3D_t point_id, MultiViewKernelMatcher& matcher,
                                TrackResult& result) {
    const Point3D& point = model.GetPoint3D(point_id);
    result.observations.resize(point.track.size());
    // The matcher works in feature-map pixels (maps may be downscaled).
    std::vector<MatchView> views(point.track.size());
    for (size_t k = 0; k < point.track.size(); ++k) {
      const TrackElement& element = point.track[k];
      ObservationRefinement& observation = result.observations[k];
      observation.point3D_id = point_id;
      observation.image_id = element.image_id;
      observation.point2D_idx = element.point2D_idx;
      observation.old_xy = model.GetImage(element.image_id).points2D.at(element.point2D_idx).xy;
      observation.new_xy = observation.old_xy;
      const FeatureMap* map = find_map(element.image_id);
      const Eigen::Vector2d& xy = observation.old_xy;
      views[k] = {map, map == nullptr ? xy
                                      : Eigen::Vector2d(map->ToMapX(xy.x()), map->ToMapY(xy.y()))};
    }
    // Back to image pixels; an unmoved position gives exactly its old xy.
    const auto to_image = [&](size_t k, const Eigen::Vector2d& map_xy) -> Eigen::Vector2d {
      const FeatureMap* map = views[k].features;
      if (map_xy == views[k].xy) return result.observations[k].old_xy;
      if (map == nullptr) return map_xy;
      return {map->FromMapX(map_xy.x()), map->FromMapY(map_xy.y())};
    };
    // Projection gate (see max_distance_to_projection_px).
    const auto near_projection = [&](size_t k, const Eigen::Vector2d& xy) {
      if (options.max_distance_to_projection_px <= 0.0) return true;
      Eigen::Vector2d projected;
      if (!ProjectInto(model, point.track[k], point.xyz, &projected)) return false;
      if ((projected - xy).norm() <= options.max_distance_to_projection_px) return true;
      ++result.num_rejected_far;
      return false;
    };
    const auto is_fixed = [&](size_t k) {
      if (options.fixed_keypoints_below.empty()) return false;
      const auto it = options.fixed_keypoints_below.find(point.track[k].image_id);
      return it != options.fixed_keypoints_below.end() && point.track[k].point2D_idx < it->second;
    };
    const size_t reference = SelectReferenceElement(model, point);
    result.observations[reference].is_reference = true;
    MatchView reference_view = views[reference];
    // A kept reference is matched as if an earlier bag had moved it.
    bool reference_moved = is_fixed(reference);
    std::vector<MatchView> query_views;
    for (std::vector<size_t> bag :
         MakeTrackBags(model, point, reference, options.max_bag_size)) {
      std::erase_if(bag, is_fixed);
      if (bag.empty()) continue;
      query_views.clear();
      for (const size_t k : bag) {
        query_views.push_back(views[k]);
      }
      // Once a bag moved the reference, later bags match against that position.
      MultiViewMatch match = matcher.Match(reference_view, query_views, reference_moved);
      if (!reference_moved && match.reference_xy != reference_view.xy &&
          !near_projection(reference, to_image(reference, match.reference_xy))) {
        // The queries were matched to a reference position the gate
        // rejects: match them again to the reference as it is.
        match = matcher.Match(reference_view, query_views, true);
      }
      bool accepted = false;
      for (size_t i = 0; i < bag.size(); ++i) {
        if (match.confidence[i] <= 0.0 || match.confidence[i] < options.min_confidence) continue;
        ObservationRefinement& observation = result.observations[bag[i]];
        const Eigen::Vector2d query_xy = to_image(bag[i], match.query_xy[i]);
        if (!near_projection(bag[i], query_xy)) continue;
        observation.new_xy = query_xy;
        observation.confidence = match.confidence[i];
        accepted = true;
      }
      if (accepted && !reference_moved) {
        reference_view.xy = match.reference_xy;
        result.observations[reference].new_xy = to_image(reference, match.reference_xy);
        result.observations[reference].confidence = match.reference_score;
        reference_moved = true;
      }
      result.refined = result.refined || accepted;
    }
    if (result.refined && options.max_track_inconsistency_px > 0.0) {
      ApplyConsistencyGate(model, point, options.max_track_inconsistency_px, &result);
    }
  };

  TrackRefinementStats stats;
  stats.num_tracks = point_ids.size();
  double movement_sum = 0.0, confidence_sum = 0.0;
  size_t num_confident = 0;
  // Chunks bound the per-observation results held at once (64 B each; 10 M
  // observations would need 640 MB).
  constexpr size_t kChunkTracks = size_t{1} << 16;
  std::vector<TrackResult> results;
  for (size_t chunk = 0; chunk < point_ids.size(); chunk += kChunkTracks) {
    const size_t chunk_end = std::min(point_ids.size(), chunk + kChunkTracks);
    results.assign(chunk_end - chunk, TrackResult());
#pragma omp parallel for schedule(dynamic, 64) num_threads(num_threads)
    for (size_t t = chunk; t < chunk_end; ++t) {
      try {
        auto& matcher = matchers[static_cast<size_t>(omp_get_thread_num())];
        if (!matcher) matcher = std::make_unique<MultiViewKernelMatcher>(options.matcher);
        refine_track(point_ids[t], *matcher, results[t - chunk]);
        const size_t count = done.fetch_add(1) + 1;
        if (progress && (count % 1024 == 0 || count == point_ids.size())) {
          const std::lock_guard<std::mutex> lock(progress_mutex);
          progress(count, point_ids.size());
        }
      } catch (...) {
        const std::lock_guard<std::mutex> lock(progress_mutex);
        if (!failure) failure = std::current_exception();
      }
    }
    if (failure) std::rethrow_exception(failure);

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
  if (stats.num_observations_moved > 0) {
    stats.mean_movement_px = movement_sum / static_cast<double>(stats.num_observations_moved);
  }
  if (num_confident > 0) {
    stats.mean_confidence = confidence_sum / static_cast<double>(num_confident);
  }
  stats.match_seconds = SecondsSince(start);
  return stats;
}

TrackRefinementStats RefineTracks(const TrackRefinementOptions& options,
                                  const ImageLoader& loader, Reconstruction* reconstruction,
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
