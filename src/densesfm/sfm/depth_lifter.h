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

// Lifting a keypoint to 3D: the model observations within this fraction of
// the image's longer side (at least 3 px) must number min_neighbours and
// agree in depth within max_depth_spread (relative, so a keypoint on a depth
// edge is not lifted); the median depth is used.
struct DepthLiftOptions {
  double neighbour_radius_fraction = 0.01;
  int min_neighbours = 3;
  double max_depth_spread = 0.03;
  bool Valid() const {
    return neighbour_radius_fraction > 0.0 && min_neighbours >= 1 && max_depth_spread >= 0.0;
  }
};

class DepthLifter {
 public:
  // The model and image must outlive the lifter.
  DepthLifter(const Reconstruction& model, const Image& image, const DepthLiftOptions& options)
      : model_(model), image_(image), options_(options),
        grid_(image, Radius(model.CameraOf(image), options.neighbour_radius_fraction)) {}

  // The world point on the ray of xy at the median depth of the observations
  // around it; none with fewer than min_neighbours of them, or when their
  // depths spread more than max_depth_spread, as on a depth edge.
  std::optional<Eigen::Vector3d> Lift(const Eigen::Vector2d& xy) const {
    std::vector<double> depths;
    grid_.ForEachWithin(xy, [&](const Point2D& p, double) {
      const double depth = (image_.cam_from_world * model_.GetPoint3D(p.point3D_id).xyz).z();
      if (depth > 0.0) depths.push_back(depth);
    });
    if (static_cast<int>(depths.size()) < options_.min_neighbours) return std::nullopt;
    std::sort(depths.begin(), depths.end());
    const double median = depths[depths.size() / 2];
    if ((depths.back() - depths.front()) > options_.max_depth_spread * median) return std::nullopt;
    const Eigen::Vector3d in_cam =
        median * model_.CameraOf(image_).CamFromImg(xy).homogeneous().eval();
    return image_.cam_from_world.Inverse() * in_cam;
  }

 private:
  // Pixels around a query whose observations give the depth.
  static double Radius(const Camera& camera, double fraction) {
    return std::max(3.0, fraction * static_cast<double>(std::max(camera.width, camera.height)));
  }

  const Reconstruction& model_;
  const Image& image_;
  DepthLiftOptions options_;
  ObservedKeypointGrid grid_;
};

}  // namespace densesfm
