#pragma once
// For tests: a model of a synthetic scene's views with their GT poses and
// dense points, as the initial SfM would give it.

#include <optional>
#include <vector>

#include <opencv2/core.hpp>

#include "densesfm/scene/reconstruction.h"
#include "densesfm/synth/synthetic_scene.h"

namespace densesfm::testing {

// The views `ids` of `scene` with GT poses and cameras, and a `step` px grid
// of surface points cast from the view `source`, each observed in every view
// of `ids` that sees it (points seen by fewer than two are left out). Colours
// come from `source_pixels` (BGR, the source view's image).
inline Reconstruction ModelWithCastPoints(const SyntheticScene& scene,
                                          const std::vector<image_t>& ids, image_t source, int step,
                                          const cv::Mat& source_pixels) {
  const Reconstruction& gt = scene.model();
  Reconstruction model;
  for (const auto& [id, camera] : gt.Cameras()) model.AddCamera(camera);
  for (const image_t id : ids) {
    Image image = gt.GetImage(id);
    image.points2D.clear();
    model.AddImage(image);
  }
  const Camera& source_camera = gt.CameraOf(gt.GetImage(source));
  for (int y = 2; y < static_cast<int>(source_camera.height); y += step) {
    for (int x = 2; x < static_cast<int>(source_camera.width); x += step) {
      const std::optional<Eigen::Vector3d> xyz =
          scene.CastRay(source, Eigen::Vector2d(x + 0.5, y + 0.5));
      if (!xyz) continue;
      std::vector<TrackElement> track;
      for (const image_t id : ids) {
        Image& image = model.GetImage(id);
        Eigen::Vector2d projected;
        if (!scene.IsVisible(id, *xyz) ||
            !model.CameraOf(image).ProjectPoint(image.cam_from_world * *xyz, &projected)) {
          continue;
        }
        Point2D p;
        p.xy = projected;
        image.points2D.push_back(p);
        track.push_back({id, static_cast<point2D_t>(image.points2D.size() - 1)});
      }
      const cv::Vec3b bgr = source_pixels.at<cv::Vec3b>(y, x);
      if (track.size() >= 2) model.AddPoint3D(*xyz, track, Vector3ub(bgr[2], bgr[1], bgr[0]));
    }
  }
  return model;
}

}  // namespace densesfm::testing
