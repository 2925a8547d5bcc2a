#include "densesfm/refinement/refinement_loop.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "densesfm/sfm/triangulation.h"
#include "densesfm/util/error.h"
#include "densesfm/util/logging.h"

namespace densesfm {
namespace {

template <typename T>
T PerIteration(const std::vector<T>& values, int iteration) {
  return values[std::min(static_cast<size_t>(iteration), values.size() - 1)];
}

// Sum of squared reprojection errors over the track (inf if behind a camera).
double TrackCost(const Reconstruction& reconstruction, const Point3D& point) {
  double cost = 0.0;
  for (const TrackElement& element : point.track) {
    const double error = reconstruction.ReprojectionError(point, element);
    cost += error * error;
  }
  return cost;
}

}  // namespace

BundleAdjustmentOptions IterativeRefinementOptions::DefaultBundleAdjustment() {
  BundleAdjustmentOptions options;
  // Cauchy at 0.125 px: the re-measured keypoints that stray from the
  // others weigh less than at 0.25-1 px (docs/BENCHMARKS.md, "Whole pipeline").
  options.loss = BundleAdjustmentOptions::Loss::kCauchy;
  options.loss_scale = 0.125;
  // At this scale the cost falls slowly for many iterations; stopping at a
  // relative change of 3e-6 instead of 1e-6 saves 6-30 % of the refinement's
  // time at the same AUC (docs/BENCHMARKS.md, "Whole pipeline").
  options.function_tolerance = 3e-6;
  // After extension the model has 5-10x the initial observations. Adjusting
  // the cameras with every k-th point (about 0.2 M observations) and solving
  // the other points against them makes the refinement BAs several times
  // faster at the same pose accuracy (docs/BENCHMARKS.md, "Refinement").
  options.max_problem_observations = 200000;
  return options;
}

TrackRefinementOptions IterativeRefinementOptions::RefinementForIteration(int iteration) const {
  TrackRefinementOptions options = refinement;
  options.matcher.search_window = PerIteration(search_windows, iteration);
  options.matcher.reference_window = PerIteration(reference_windows, iteration);
  // Anchors cannot outnumber the pixels of a smaller window.
  options.matcher.num_anchors =
      std::min(options.matcher.num_anchors, options.matcher.search_window);
  options.matcher.query_stride =
      std::min(options.matcher.query_stride, std::max(1, options.matcher.search_window / 2));
  options.matcher.fine_window =
      std::min(options.matcher.fine_window, options.matcher.search_window);
  return options;
}

RayRefinementOptions IterativeRefinementOptions::RayRefinementInLoop() const {
  RayRefinementOptions options = ray;
  // With known poses the projections are the best keypoints there are.
  options.project_keypoints = options.project_keypoints || known_poses;
  if (keep_matched_keypoints) options.fixed_keypoints_below = refinement.fixed_keypoints_below;
  return options;
}

BundleAdjustmentOptions IterativeRefinementOptions::BundleAdjustmentForIteration(
    int iteration) const {
  BundleAdjustmentOptions options = bundle_adjustment;
  options.filter_max_reproj_error = FilterThresholdForIteration(iteration);
  if (known_poses) options.FixCameras();
  return options;
}

double IterativeRefinementOptions::FilterThresholdForIteration(int iteration) const {
  return PerIteration(filter_max_reproj_errors, iteration);
}

void IterativeRefinementOptions::Check() const {
  DENSESFM_CHECK_OPTION("iterative refinement", num_iterations >= 0);
  DENSESFM_CHECK_OPTION("iterative refinement", !search_windows.empty());
  DENSESFM_CHECK_OPTION("iterative refinement", !reference_windows.empty());
  DENSESFM_CHECK_OPTION("iterative refinement", !filter_max_reproj_errors.empty());
  DENSESFM_CHECK_OPTION("iterative refinement", max_refiner_rounds >= 1);
  DENSESFM_CHECK_OPTION("iterative refinement", refiner_stop_ratio >= 0.0);
  DENSESFM_CHECK_OPTION("iterative refinement", min_mean_movement_px >= 0.0);
  for (int i = 0; i < std::max(num_iterations, 1); ++i) {
    RefinementForIteration(i).Check();
    DENSESFM_CHECK_OPTION("iterative refinement", FilterThresholdForIteration(i) > 0.0);
  }
  if (run_bundle_adjustment) bundle_adjustment.Check();
  if (photometric_polish) polish.Check();
  if (ray_refinement) ray.Check();
}

LoopStatistics ComputeLoopStatistics(const Reconstruction& reconstruction) {
  LoopStatistics stats;
  stats.num_points = reconstruction.Points3D().size();
  stats.num_observations = reconstruction.NumObservations();
  stats.mean_reprojection_error = reconstruction.ComputeMeanReprojectionError();
  return stats;
}

ObservationErrors ComputeObservationErrors(const Reconstruction& reconstruction) {
  ObservationErrors errors;
  for (const auto& [id, image] : reconstruction.Images()) {
    errors[id].assign(image.points2D.size(), std::numeric_limits<float>::quiet_NaN());
  }
  for (const auto& [id, point] : reconstruction.Points3D()) {
    for (const TrackElement& element : point.track) {
      errors[element.image_id][element.point2D_idx] =
          static_cast<float>(reconstruction.ReprojectionError(point, element));
    }
  }
  return errors;
}

SharedObservationErrors CompareObservationErrors(const ObservationErrors& before,
                                                 const Reconstruction& after) {
  SharedObservationErrors result;
  double sum_before = 0.0, sum_after = 0.0;
  for (const auto& [id, point] : after.Points3D()) {
    for (const TrackElement& element : point.track) {
      const auto it = before.find(element.image_id);
      if (it == before.end() || element.point2D_idx >= it->second.size()) continue;
      const double error_before = it->second[element.point2D_idx];
      const double error_after = after.ReprojectionError(point, element);
      if (!std::isfinite(error_before) || !std::isfinite(error_after)) continue;
      sum_before += error_before;
      sum_after += error_after;
      ++result.num_observations;
    }
  }
  if (result.num_observations > 0) {
    result.mean_before_px = sum_before / static_cast<double>(result.num_observations);
    result.mean_after_px = sum_after / static_cast<double>(result.num_observations);
  }
  return result;
}

std::string LoopStatistics::Report() const {
  return fmt::format("{} points, {} observations, mean reprojection error {:.3f} px", num_points,
                     num_observations, mean_reprojection_error);
}

std::string IterationSummary::Report() const {
  std::string refiners;
  if (refinement.num_tracks > 0) {
    refiners += fmt::format(
        "kernelized matcher: {} tracks at {:.0f} tracks/s, {} observations moved by {:.3f} px on "
        "average (kept back: {} by the projection gate, {} by the consistency gate); ",
        refinement.num_tracks, refinement.TracksPerSecond(), refinement.num_observations_moved,
        refinement.mean_movement_px, refinement.num_rejected_far,
        refinement.num_rejected_inconsistent);
  }
  if (ray.num_tracks > 0) refiners += ray.Report() + "; ";
  if (polish.num_queries > 0) refiners += polish.Report() + "; ";
  return fmt::format("{}{} points re-triangulated, {} BA round(s) in {:.2f} s -> {}", refiners,
                     num_retriangulated, num_refiner_rounds, bundle_adjustment_seconds,
                     after.Report());
}

size_t RetriangulatePoints(Reconstruction* reconstruction) {
  if (reconstruction == nullptr) ThrowError("refinement: no reconstruction given");
  size_t moved = 0;
  std::vector<Rigid3d> poses;
  std::vector<Eigen::Vector2d> normalized;
  for (const auto& [point_id, point] : reconstruction->Points3D()) {
    if (point.track.size() < 2) continue;
    poses.clear();
    normalized.clear();
    for (const TrackElement& element : point.track) {
      const Image& image = reconstruction->GetImage(element.image_id);
      poses.push_back(image.cam_from_world);
      normalized.push_back(
          reconstruction->CameraOf(image).CamFromImg(image.points2D[element.point2D_idx].xy));
    }
    Point3D candidate = point;
    if (!TriangulateDlt(poses, normalized, &candidate.xyz)) continue;
    if (TrackCost(*reconstruction, candidate) < TrackCost(*reconstruction, point)) {
      reconstruction->GetPoint3D(point_id).xyz = candidate.xyz;
      ++moved;
    }
  }
  return moved;
}

IterativeRefinementSummary RunIterativeRefinement(const IterativeRefinementOptions& options,
                                                  const ImageLoader& loader,
                                                  Reconstruction* reconstruction,
                                                  const RefinementProgress& progress,
                                                  const IterationCallback& on_iteration,
                                                  const TrackSteps& track_steps) {
  options.Check();
  if (reconstruction == nullptr) ThrowError("refinement: no reconstruction given");
  IterativeRefinementSummary summary;
  summary.before = ComputeLoopStatistics(*reconstruction);
  if (options.num_iterations == 0) return summary;
  for (int i = 0; i < options.num_iterations; ++i) {
    IterationSummary iteration;
    if (options.refine_tracks) {
      // The loader overload computes the feature maps per iteration and frees
      // them on return, before bundle adjustment, so the two largest
      // allocations (maps: 44 B per pixel; Ceres: ~0.75 KB per observation)
      // never coexist; the maps take seconds against minutes of matching.
      iteration.refinement =
          i == 0 && track_steps.match_tracks
              ? track_steps.match_tracks(options.RefinementForIteration(i), reconstruction)
              : RefineTracks(options.RefinementForIteration(i), loader, reconstruction, progress);
      const TrackRefinementStats& r = iteration.refinement;
      summary.feature_seconds += r.feature_seconds;
      summary.feature_bytes = std::max(summary.feature_bytes, r.feature_bytes);
      spdlog::info("refinement: feature maps ({:.1f} MB) computed in {:.2f} s",
                   static_cast<double>(r.feature_bytes) / 1e6, r.feature_seconds);
    }
    if (options.photometric_polish) {
      iteration.polish = PolishTracks(options.polish, loader, reconstruction);
      spdlog::info("refinement iteration {}: {}", options.first_iteration_number + i,
                   iteration.polish.Report());
    }
    if (options.ray_refinement) {
      const RayRefinementOptions ray = options.RayRefinementInLoop();
      iteration.ray = i == 0 && track_steps.refine_rays
                          ? track_steps.refine_rays(ray, reconstruction)
                          : RefineTracksAlongRays(ray, loader, reconstruction);
      spdlog::info("refinement iteration {}: {}", options.first_iteration_number + i,
                   iteration.ray.Report());
    }
    if ((options.refine_tracks || options.photometric_polish || options.ray_refinement) &&
        options.retriangulate) {
      iteration.num_retriangulated = RetriangulatePoints(reconstruction);
    }
    summary.refinement.push_back(iteration.refinement);
    if (options.run_bundle_adjustment) {
      const BundleAdjustmentOptions ba = options.BundleAdjustmentForIteration(i);
      for (int round = 0; round < options.max_refiner_rounds; ++round) {
        const size_t observations = reconstruction->NumObservations();
        summary.bundle_adjustment.push_back(RunBundleAdjustment(ba, reconstruction));
        const BundleAdjustmentSummary& last = summary.bundle_adjustment.back();
        ++iteration.num_refiner_rounds;
        iteration.bundle_adjustment_seconds += last.total_seconds;
        spdlog::info("refinement iteration {} BA round {}: {}", options.first_iteration_number + i,
                     round + 1, last.Report());
        const double changed = static_cast<double>(last.filter.num_observations_removed);
        if (observations == 0 ||
            changed <= options.refiner_stop_ratio * static_cast<double>(observations)) {
          break;
        }
      }
    } else {
      reconstruction->UpdatePoint3DErrors();
    }
    iteration.after = ComputeLoopStatistics(*reconstruction);
    spdlog::info("refinement iteration {}: {}", options.first_iteration_number + i,
                 iteration.Report());
    if (on_iteration) on_iteration(i, iteration);
    summary.iterations.push_back(iteration);
    if (options.refine_tracks &&
        iteration.refinement.mean_movement_px < options.min_mean_movement_px) {
      summary.stopped_early = i + 1 < options.num_iterations;
      break;
    }
  }
  return summary;
}

}  // namespace densesfm
