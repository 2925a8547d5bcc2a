#pragma once
// Ground-truth tracks on synthetic scenes for the refinement tests.

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "densesfm/refinement/track_refinement.h"
#include "densesfm/synth/synthetic_scene.h"

namespace densesfm::refinement_test {

inline SyntheticSceneOptions SceneOptions(int num_images = 6) {
  SyntheticSceneOptions options;
  options.num_images = num_images;
  options.add_occluder = false;
  options.num_gt_points = 100;
  // 4 degrees between neighbouring views (20 in total). Over the default 60
  // degrees patches distort enough that untrained features lose accuracy.
  options.orbit_arc_degrees = 20.0;
  options.seed = 7;
  return options;
}

inline std::vector<cv::Mat> ImagesById(const SyntheticScene& scene) {
  std::vector<cv::Mat> images;
  for (const SyntheticView& view : scene.views()) {
    if (images.size() <= view.image_id) images.resize(view.image_id + 1);
    images[view.image_id] = view.image;
  }
  return images;
}

// Tracks of min_length..max_length views: a random pixel of a random image
// is cast onto the surface and projected exactly into the views that see it,
// keeping a margin from the image borders.
inline Reconstruction MakeGtTracks(const SyntheticScene& scene, int num_tracks, int min_length,
                                   int max_length, unsigned seed, double margin = 16.0) {
  Reconstruction model = scene.model();
  std::mt19937 rng(seed);
  std::vector<image_t> image_ids;
  for (const auto& [image_id, image] : model.Images()) image_ids.push_back(image_id);
  int made = 0;
  for (int attempt = 0; attempt < 50 * num_tracks && made < num_tracks; ++attempt) {
    const image_t source = image_ids[rng() % image_ids.size()];
    const Camera& camera = model.CameraOf(model.GetImage(source));
    std::uniform_real_distribution<double> ux(margin, static_cast<double>(camera.width) - margin);
    std::uniform_real_distribution<double> uy(margin, static_cast<double>(camera.height) - margin);
    const auto hit = scene.CastRay(source, Eigen::Vector2d(ux(rng), uy(rng)));
    if (!hit) continue;
    std::vector<std::pair<image_t, Eigen::Vector2d>> views;
    std::vector<image_t> order = image_ids;
    std::shuffle(order.begin(), order.end(), rng);
    for (const image_t image_id : order) {
      if (static_cast<int>(views.size()) >= max_length) break;
      if (!scene.IsVisible(image_id, *hit)) continue;
      const Image& image = model.GetImage(image_id);
      const Camera& cam = model.CameraOf(image);
      Eigen::Vector2d xy;
      if (!cam.ProjectPoint(image.cam_from_world * *hit, &xy)) continue;
      if (xy.x() < margin || xy.y() < margin || xy.x() > cam.width - margin ||
          xy.y() > cam.height - margin) {
        continue;
      }
      views.emplace_back(image_id, xy);
    }
    if (static_cast<int>(views.size()) < min_length) continue;
    std::vector<TrackElement> track;
    for (const auto& [image_id, xy] : views) {
      Image& image = model.GetImage(image_id);
      Point2D point2D;
      point2D.xy = xy;
      image.points2D.push_back(point2D);
      track.push_back({image_id, static_cast<point2D_t>(image.points2D.size() - 1)});
    }
    model.AddPoint3D(*hit, track);
    ++made;
  }
  return model;
}

inline void PerturbKeypoints(double sigma, unsigned seed, Reconstruction* model) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  for (const auto& [point_id, point] : model->Points3D()) {
    for (const TrackElement& element : point.track) {
      Eigen::Vector2d& xy = model->GetImage(element.image_id).points2D[element.point2D_idx].xy;
      xy += Eigen::Vector2d(noise(rng), noise(rng));
    }
  }
}

struct QueryError {
  double error = 0.0;  // Pixels, against the GT correspondence of the reference.
  double confidence = 0.0;
};

// Query errors relative to the GT correspondence of each track's (refined)
// reference keypoint, read from the model.
inline std::vector<QueryError> RelativeQueryErrors(
    const SyntheticScene& scene, const Reconstruction& model,
    const std::vector<ObservationRefinement>& details) {
  std::vector<QueryError> errors;
  std::unordered_map<point3D_t, const ObservationRefinement*> references;
  for (const ObservationRefinement& o : details) {
    if (o.is_reference) references[o.point3D_id] = &o;
  }
  for (const ObservationRefinement& o : details) {
    if (o.is_reference) continue;
    const ObservationRefinement& reference = *references.at(o.point3D_id);
    const Eigen::Vector2d ref_xy =
        model.GetImage(reference.image_id).points2D[reference.point2D_idx].xy;
    const auto gt = scene.Correspondence(reference.image_id, o.image_id, ref_xy);
    if (!gt) continue;
    const Eigen::Vector2d xy = model.GetImage(o.image_id).points2D[o.point2D_idx].xy;
    errors.push_back({(xy - *gt).norm(), o.confidence});
  }
  return errors;
}

inline double Median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2),
                   values.end());
  return values[values.size() / 2];
}

inline std::vector<double> ErrorsOf(const std::vector<QueryError>& errors) {
  std::vector<double> values;
  for (const QueryError& e : errors) values.push_back(e.error);
  return values;
}

// Query errors against the GT correspondence of each track's reference
// keypoint (which the polish keeps), read from the model.
inline std::vector<double> QueryErrors(const SyntheticScene& scene, const Reconstruction& model) {
  std::vector<double> errors;
  for (const auto& [point_id, point] : model.Points3D()) {
    const TrackElement& reference = point.track[SelectReferenceElement(model, point)];
    const Eigen::Vector2d ref_xy =
        model.GetImage(reference.image_id).points2D[reference.point2D_idx].xy;
    for (const TrackElement& element : point.track) {
      if (element.image_id == reference.image_id) continue;
      const auto gt = scene.Correspondence(reference.image_id, element.image_id, ref_xy);
      if (!gt) continue;
      errors.push_back(
          (model.GetImage(element.image_id).points2D[element.point2D_idx].xy - *gt).norm());
    }
  }
  return errors;
}

// Moves each point along its reference ray by up to `max_depth_fraction` of
// its depth and puts the query keypoints at the moved point's projections,
// as the track extension does with an imprecise point; the reference
// keypoint stays exact.
inline void ShiftPointsAlongReferenceRays(double max_depth_fraction, unsigned seed,
                                          Reconstruction* model) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> shift(-max_depth_fraction, max_depth_fraction);
  for (const point3D_t point_id : model->Points3D().InsertionOrder()) {
    Point3D& point = model->GetPoint3D(point_id);
    const TrackElement& reference = point.track[SelectReferenceElement(*model, point)];
    const Eigen::Vector3d centre = model->GetImage(reference.image_id).ProjectionCenter();
    point.xyz = centre + (1.0 + shift(rng)) * (point.xyz - centre);
    for (const TrackElement& element : point.track) {
      if (element.image_id == reference.image_id) continue;
      const Image& image = model->GetImage(element.image_id);
      model->CameraOf(image).ProjectPoint(
          image.cam_from_world * point.xyz,
          &model->GetImage(element.image_id).points2D[element.point2D_idx].xy);
    }
  }
}

}  // namespace densesfm::refinement_test
