#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/rigid3.h"
#include "densesfm/scene/types.h"

namespace densesfm {

struct Point2D {
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();  // Pixels, COLMAP convention.
  point3D_t point3D_id = kInvalidPoint3DId;
  bool HasPoint3D() const { return point3D_id != kInvalidPoint3DId; }
};

// A registered image. As in COLMAP 3.8 model files, only images with a pose
// are part of a model.
struct Image {
  image_t image_id = kInvalidImageId;
  std::string name;  // Path relative to the image folder, as COLMAP stores it.
  camera_t camera_id = kInvalidCameraId;
  Rigid3d cam_from_world;
  std::vector<Point2D> points2D;

  Eigen::Vector3d ProjectionCenter() const { return cam_from_world.Inverse().translation; }
  // The camera's +z axis in world coordinates.
  Eigen::Vector3d ViewingDirection() const {
    return cam_from_world.rotation.inverse() * Eigen::Vector3d::UnitZ();
  }
  size_t NumPoints3D() const {
    size_t count = 0;
    for (const Point2D& p : points2D) count += p.HasPoint3D() ? 1 : 0;
    return count;
  }
};

}  // namespace densesfm
