#pragma once

#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/types.h"

namespace densesfm {

struct TrackElement {
  image_t image_id = kInvalidImageId;
  point2D_t point2D_idx = kInvalidPoint2DIdx;
  bool operator==(const TrackElement&) const = default;
};

struct Point3D {
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  Vector3ub color = Vector3ub::Zero();
  double error = -1.0;  // Mean reprojection error in pixels; -1 when unknown.
  std::vector<TrackElement> track;
};

}  // namespace densesfm
