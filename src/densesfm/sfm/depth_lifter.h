#pragma once
// World points on the rays of a registered image's pixels, at the depth of
// the model's observations around them. Lifts 2D matches to 2D-3D ones (the
// sparse rescue) and to 3D-3D ones between two models (model merging).

#include <algorithm>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/reconstruction.h"
#include "densesfm/sfm/keypoint_grid.h"

namespace densesfm {

class DepthLifter {
 public:
  // The model and image must outlive the lifter. radius: pixels around a
  // query whose observations give the depth.
  DepthLifter(const Reconstruction& model, const Image& image, double radius)
      : model_(model), image_(image), grid_(image, radius) {}

  // A radius of this fraction of the camera's longer side, at least 3 px.
  static double Radius(const Camera& camera, double fraction) {
    return std::max(3.0, fraction * static_cast<double>(std::max(camera.width, camera.height)));
  }

  // The world point on the ray of xy at the median depth of the observations
  // within the radius: none with fewer than min_neighbours of them, or when
  // their depths spread more than max_spread (relative to the median) as on a
  // depth edge.
  std::optional<Eigen::Vector3d> Lift(const Eigen::Vector2d& xy, int min_neighbours,
                                      double max_spread) const {
    std::vector<double> depths;
    grid_.ForEachWithin(xy, [&](const Point2D& p, double) {
      const double depth = (image_.cam_from_world * model_.GetPoint3D(p.point3D_id).xyz).z();
      if (depth > 0.0) depths.push_back(depth);
    });
    if (static_cast<int>(depths.size()) < min_neighbours) return std::nullopt;
    std::sort(depths.begin(), depths.end());
    const double median = depths[depths.size() / 2];
    if ((depths.back() - depths.front()) > max_spread * median) return std::nullopt;
    const Eigen::Vector3d in_cam =
        median * model_.CameraOf(image_).CamFromImg(xy).homogeneous().eval();
    return image_.cam_from_world.Inverse() * in_cam;
  }

 private:
  const Reconstruction& model_;
  const Image& image_;
  ObservedKeypointGrid grid_;
};

}  // namespace densesfm
