#include "densesfm/splatting/track_extension.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <unordered_map>
#include <vector>

#include <Eigen/Geometry>
#include <fmt/format.h>

#include "densesfm/splatting/raster_kernels.h"
#include "densesfm/splatting/rasterizer.h"
#include "densesfm/util/error.h"
#include "densesfm/util/progress.h"

namespace densesfm {

void TrackExtensionOptions::Check() const {
  visibility.Check();
  DENSESFM_CHECK_OPTION("track extension", max_sampson_error_px > 0);
  DENSESFM_CHECK_OPTION("track extension", max_track_length == 0 || max_track_length >= 2);
}

namespace {

// The registered images, each next one the farthest from the camera centres
// of those before it (the first: the lowest id).
std::vector<image_t> FarthestCameraOrder(const Reconstruction& rec) {
  std::vector<image_t> ids;
  std::vector<Eigen::Vector3d> centres;
  for (const auto& [id, image] : rec.Images()) {
    ids.push_back(id);
    centres.push_back(image.ProjectionCenter());
  }
  std::vector<double> distance(ids.size(), std::numeric_limits<double>::infinity());
  std::vector<char> taken(ids.size(), 0);
  std::vector<image_t> order;
  size_t next = 0;
  for (size_t k = 0; k < ids.size(); ++k) {
    taken[next] = 1;
    order.push_back(ids[next]);
    size_t farthest = 0;
    double best = -1.0;
    for (size_t i = 0; i < ids.size(); ++i) {
      if (taken[i]) continue;
      distance[i] = std::min(distance[i], (centres[i] - centres[next]).squaredNorm());
      if (distance[i] > best) best = distance[i], farthest = i;
    }
    next = farthest;
  }
  return order;
}

enum class Verdict { kSkip, kOutsideImage, kInconsistent, kAdd };

struct Candidate {
  Verdict verdict = Verdict::kSkip;
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();
};

// Whether a point the Gaussians show as visible in `image` gains that view:
// skipped when the view is in its track or the track is full, refused when it
// projects outside the image or fails the epipolar check against any of its
// original observations (Eq. 4).
// `fundamental` maps each image to F from it to `image` (undistorted pixels).
Candidate CheckCandidate(const Reconstruction& rec, const Point3D& point,
                         const std::vector<TrackElement>& original, const Image& image,
                         const Camera& camera,
                         const std::unordered_map<image_t, Eigen::Matrix3d>& fundamental,
                         const TrackExtensionOptions& options) {
  Candidate candidate;
  const size_t max_length = static_cast<size_t>(options.max_track_length);
  for (const TrackElement& el : point.track) {
    if (el.image_id == image.image_id) return candidate;
  }
  if (max_length > 0 && point.track.size() >= max_length) return candidate;
  Eigen::Vector2d& xy = candidate.xy;
  if (!camera.ProjectPoint(image.cam_from_world * point.xyz, &xy) || xy.x() < 0 || xy.y() < 0 ||
      xy.x() >= static_cast<double>(camera.width) || xy.y() >= static_cast<double>(camera.height)) {
    candidate.verdict = Verdict::kOutsideImage;
    return candidate;
  }
  const Eigen::Vector3d x2 = UndistortedPixel(camera, xy);
  for (const TrackElement& el : original) {
    const Image& other = rec.GetImage(el.image_id);
    const Eigen::Vector3d x1 =
        UndistortedPixel(rec.CameraOf(other), other.points2D[el.point2D_idx].xy);
    const double d = SampsonDistance(fundamental.at(el.image_id), x1, x2);
    if (d > options.max_sampson_error_px) {
      candidate.verdict = Verdict::kInconsistent;
      return candidate;
    }
  }
  candidate.verdict = Verdict::kAdd;
  return candidate;
}

}  // namespace

TrackExtensionReport ExtendTracks(const Gaussians& gaussians, const SfmGaussianInfo& info,
                                  const TrackExtensionOptions& options,
                                  Reconstruction* reconstruction,
                                  std::vector<std::vector<float>>* visibility_out) {
  options.Check();
  if (info.point_ids.size() != gaussians.num_fixed) {
    ThrowError("track extension: {} SfM Gaussians but {} point ids", gaussians.num_fixed,
               info.point_ids.size());
  }
  Reconstruction& rec = *reconstruction;
  TrackExtensionReport report;
  report.num_points = rec.Points3D().size();
  report.mean_track_length_before = rec.MeanTrackLength();
  report.histogram_before = rec.TrackLengthHistogram();
  // Original observations, frozen before any extension.
  std::vector<std::vector<TrackElement>> original(info.point_ids.size());
  for (size_t g = 0; g < info.point_ids.size(); ++g) {
    original[g] = rec.GetPoint3D(info.point_ids[g]).track;
  }
  std::vector<char> extended(info.point_ids.size(), 0);
  if (visibility_out != nullptr) visibility_out->clear();
  double visibility_ms = 0.0;
  size_t num_views = 0;
  std::vector<image_t> image_ids;
  for (const auto& [id, image] : rec.Images()) image_ids.push_back(id);
  const std::vector<image_t> ascending_ids = image_ids;
  const size_t max_length = static_cast<size_t>(options.max_track_length);
  if (max_length > 0 && image_ids.size() > max_length) image_ids = FarthestCameraOrder(rec);
  if (visibility_out != nullptr) visibility_out->resize(image_ids.size());
  ProgressBar progress("track extension", image_ids.size());
  for (const image_t image_id : image_ids) {
    Image& image = rec.GetImage(image_id);
    const Camera& camera = rec.CameraOf(image);
    const auto t0 = std::chrono::steady_clock::now();
    const std::vector<float> vis = ComputeSfmVisibility(
        gaussians, RenderCamera<float>::FromImage(camera, image, 1.0), options.visibility);
    visibility_ms +=
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    ++num_views;
    // Each Gaussian is one point, so its decision in this view reads only
    // its own track: decide in parallel, then add in Gaussian order, which
    // gives the same model with any thread count.
    std::unordered_map<image_t, Eigen::Matrix3d> fundamental;
    for (const auto& [other_id, other] : rec.Images()) {
      fundamental.emplace(other_id, FundamentalMatrix(rec.CameraOf(other), other, camera, image));
    }
    std::vector<Candidate> candidates(vis.size());
#pragma omp parallel for schedule(dynamic, 4096) if (raster_internal::WorthParallel(vis.size()))
    for (size_t g = 0; g < vis.size(); ++g) {
      if (!(vis[g] > options.visibility.threshold)) continue;
      candidates[g] = CheckCandidate(rec, rec.GetPoint3D(info.point_ids[g]), original[g], image,
                                     camera, fundamental, options);
    }
    for (size_t g = 0; g < candidates.size(); ++g) {
      const Candidate& candidate = candidates[g];
      if (candidate.verdict == Verdict::kSkip) continue;
      ++report.visible_candidates;
      if (candidate.verdict == Verdict::kOutsideImage) {
        ++report.rejected_projection;
        continue;
      }
      if (candidate.verdict == Verdict::kInconsistent) {
        ++report.rejected_geometry;
        continue;
      }
      Point2D p2;
      p2.xy = candidate.xy;
      image.points2D.push_back(p2);
      rec.AddObservation(info.point_ids[g],
                         TrackElement{image_id, static_cast<point2D_t>(image.points2D.size() - 1)});
      ++report.observations_added;
      extended[g] = 1;
    }
    progress.Tick();
    progress.SetStatus(fmt::format("{} observations added", report.observations_added));
    if (visibility_out != nullptr) {
      const auto position = std::lower_bound(ascending_ids.begin(), ascending_ids.end(), image_id);
      (*visibility_out)[static_cast<size_t>(position - ascending_ids.begin())] = vis;
    }
  }
  for (char e : extended) report.tracks_extended += e ? 1 : 0;
  report.mean_track_length_after = rec.MeanTrackLength();
  report.histogram_after = rec.TrackLengthHistogram();
  report.visibility_ms_per_view = num_views > 0 ? visibility_ms / num_views : 0.0;
  return report;
}

}  // namespace densesfm
