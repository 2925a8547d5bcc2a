#include "densesfm/eval/observation_eval.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <unordered_map>

#include "densesfm/gt/npz.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/median.h"

namespace densesfm {
namespace {

// GT camera and pose of a model image, by name.
struct GtView {
  const Camera* camera = nullptr;
  Rigid3d cam_from_world;
  Rigid3d world_from_cam;
  const DepthMap* depth = nullptr;
};

// The GT surface point seen at xy, or false on a hole or a depth edge.
bool LiftToSurface(const GtView& view, const Eigen::Vector2d& xy, double max_step,
                   Eigen::Vector3d* world) {
  double z = 0.0;
  if (!view.depth->Sample(xy, max_step, &z)) return false;
  const Eigen::Vector2d uv = view.camera->CamFromImg(xy);
  *world = view.world_from_cam * (z * Eigen::Vector3d(uv.x(), uv.y(), 1.0));
  return true;
}

// Exact position of `world` in the view, or false where the surface hides it.
bool ProjectVisible(const GtView& view, const Eigen::Vector3d& world,
                    const ObservationEvalOptions& options, Eigen::Vector2d* xy) {
  const Eigen::Vector3d cam = view.cam_from_world * world;
  if (!(cam.z() > 0.0) || !view.camera->ProjectPoint(cam, xy)) return false;
  double z = 0.0;
  if (!view.depth->Sample(*xy, options.max_relative_depth_step, &z)) return false;
  return std::abs(cam.z() - z) <= options.max_relative_depth_difference * z;
}

}  // namespace

bool DepthMap::Sample(const Eigen::Vector2d& xy, double max_relative_step, double* z) const {
  const double x = xy.x() - 0.5, y = xy.y() - 0.5;
  if (!(x >= 0.0 && y >= 0.0 && x <= width - 1.0 && y <= height - 1.0)) return false;
  const int x0 = std::min(static_cast<int>(x), width - 2 < 0 ? 0 : width - 2);
  const int y0 = std::min(static_cast<int>(y), height - 2 < 0 ? 0 : height - 2);
  const int x1 = std::min(x0 + 1, width - 1), y1 = std::min(y0 + 1, height - 1);
  const double fx = x - x0, fy = y - y0;
  const double d00 = depth[static_cast<size_t>(y0) * width + x0];
  const double d01 = depth[static_cast<size_t>(y0) * width + x1];
  const double d10 = depth[static_cast<size_t>(y1) * width + x0];
  const double d11 = depth[static_cast<size_t>(y1) * width + x1];
  const double lo = std::min({d00, d01, d10, d11}), hi = std::max({d00, d01, d10, d11});
  if (!(lo > 0.0) || hi - lo > max_relative_step * 0.5 * (hi + lo)) return false;
  *z = (1 - fy) * ((1 - fx) * d00 + fx * d01) + fy * ((1 - fx) * d10 + fx * d11);
  return true;
}

DepthMap ReadDepthMapNpy(const std::filesystem::path& path) {
  const NpyArray array = ParseNpy(ReadFileToString(path), path.string());
  if (array.shape.size() != 2 || array.shape[0] == 0 || array.shape[1] == 0) {
    ThrowError("{}: a depth map must be a non-empty 2-D array", path.string());
  }
  DepthMap map;
  map.height = static_cast<int>(array.shape[0]);
  map.width = static_cast<int>(array.shape[1]);
  map.depth.assign(array.data.begin(), array.data.end());
  return map;
}

void ObservationEvalOptions::Check() const {
  DENSESFM_CHECK_OPTION("observation_eval", max_relative_depth_difference > 0.0);
  DENSESFM_CHECK_OPTION("observation_eval", max_relative_depth_step > 0.0);
  for (const double t : thresholds_px) DENSESFM_CHECK_OPTION("observation_eval", t > 0.0);
}

ObservationEvaluation EvaluateObservations(const Reconstruction& model, const Reconstruction& gt,
                                           const std::map<std::string, DepthMap>& depth_maps,
                                           const ObservationEvalOptions& options) {
  options.Check();
  std::unordered_map<image_t, GtView> views;
  for (const auto& [image_id, image] : model.Images()) {
    const Image* gt_image = gt.FindImageWithName(image.name);
    const auto depth = depth_maps.find(image.name);
    if (gt_image == nullptr || depth == depth_maps.end()) continue;
    views[image_id] = {&gt.CameraOf(*gt_image), gt_image->cam_from_world,
                       gt_image->cam_from_world.Inverse(), &depth->second};
  }
  ObservationEvaluation result;
  result.thresholds_px = options.thresholds_px;
  std::vector<Eigen::Vector3d> lifted;
  std::vector<bool> has_lift;
  std::vector<double> pair_errors;
  for (const point3D_t point_id : model.Points3D().InsertionOrder()) {
    const Point3D& point = model.Points3D().at(point_id);
    if (point.track.size() < 2) continue;
    result.num_observations += point.track.size();
    const size_t n = point.track.size();
    lifted.assign(n, Eigen::Vector3d::Zero());
    has_lift.assign(n, false);
    for (size_t a = 0; a < n; ++a) {
      const auto view = views.find(point.track[a].image_id);
      if (view == views.end()) continue;
      const Eigen::Vector2d& xy =
          model.GetImage(point.track[a].image_id).points2D.at(point.track[a].point2D_idx).xy;
      has_lift[a] = LiftToSurface(view->second, xy, options.max_relative_depth_step, &lifted[a]);
    }
    for (size_t b = 0; b < n; ++b) {
      const auto view = views.find(point.track[b].image_id);
      if (view == views.end()) continue;
      const Image& image = model.GetImage(point.track[b].image_id);
      const Eigen::Vector2d& xy = image.points2D.at(point.track[b].point2D_idx).xy;
      pair_errors.clear();
      for (size_t a = 0; a < n; ++a) {
        Eigen::Vector2d exact;
        if (a == b || !has_lift[a] || !ProjectVisible(view->second, lifted[a], options, &exact)) {
          continue;
        }
        pair_errors.push_back((exact - xy).norm());
      }
      if (pair_errors.empty()) continue;
      result.errors.push_back(
          {image.name, point.track[b].point2D_idx, point_id, xy, Median(pair_errors)});
    }
  }
  result.num_scored = result.errors.size();
  result.fraction_within.assign(options.thresholds_px.size(), 0.0);
  if (result.errors.empty()) return result;
  std::vector<double> values;
  values.reserve(result.errors.size());
  for (const ObservationError& e : result.errors) values.push_back(e.error_px);
  result.mean_px = std::accumulate(values.begin(), values.end(), 0.0) / values.size();
  for (size_t t = 0; t < options.thresholds_px.size(); ++t) {
    const auto within = std::count_if(values.begin(), values.end(),
                                      [&](double v) { return v <= options.thresholds_px[t]; });
    result.fraction_within[t] = static_cast<double>(within) / values.size();
  }
  result.median_px = Median(std::move(values));
  return result;
}

ObservationChange CompareObservations(const ObservationEvaluation& before,
                                      const ObservationEvaluation& after, double moved_px) {
  std::map<std::pair<std::string, point2D_t>, const ObservationError*> earlier;
  for (const ObservationError& e : before.errors) earlier[{e.image_name, e.point2D_idx}] = &e;
  ObservationChange change;
  size_t num_unmoved = 0;
  for (const ObservationError& e : after.errors) {
    const auto it = earlier.find({e.image_name, e.point2D_idx});
    if (it == earlier.end()) continue;
    ++change.num_common;
    const bool moved = (it->second->xy - e.xy).norm() > moved_px;
    const double delta = e.error_px - it->second->error_px;
    if (moved) {
      ++change.num_moved;
      change.mean_before_moved_px += it->second->error_px;
      change.mean_after_moved_px += e.error_px;
      change.num_improved += delta < -0.05 ? 1 : 0;
      change.num_worsened += delta > 0.05 ? 1 : 0;
    } else {
      ++num_unmoved;
      change.mean_before_unmoved_px += it->second->error_px;
      change.mean_after_unmoved_px += e.error_px;
    }
  }
  if (change.num_moved > 0) {
    change.mean_before_moved_px /= change.num_moved;
    change.mean_after_moved_px /= change.num_moved;
  }
  if (num_unmoved > 0) {
    change.mean_before_unmoved_px /= num_unmoved;
    change.mean_after_unmoved_px /= num_unmoved;
  }
  return change;
}

}  // namespace densesfm
