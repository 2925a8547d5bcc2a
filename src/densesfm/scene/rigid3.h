#pragma once
// Rigid transform target_from_source: x_target = rotation * x_source + translation.

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "densesfm/scene/types.h"

namespace densesfm {

struct Rigid3d {
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Rigid3d() = default;
  Rigid3d(const Eigen::Quaterniond& rotation, const Eigen::Vector3d& translation)
      : rotation(rotation), translation(translation) {}
  static Rigid3d FromMatrix(const Matrix3x4d& matrix);

  Matrix3x4d ToMatrix() const;
  Rigid3d Inverse() const;
  Eigen::Vector3d operator*(const Eigen::Vector3d& point) const {
    return rotation * point + translation;
  }
};

// Composition: (a * b)(x) = a(b(x)).
Rigid3d operator*(const Rigid3d& a, const Rigid3d& b);

// cam_from_world of a camera at `centre` looking at `target`: camera +z toward
// the target, +x to the right, +y down (world z up).
Rigid3d LookAt(const Eigen::Vector3d& centre, const Eigen::Vector3d& target);

// Similarity transform target_from_source: x_target = scale * R * x_source + t.
struct Sim3d {
  double scale = 1.0;
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();

  Eigen::Vector3d operator*(const Eigen::Vector3d& point) const {
    return scale * (rotation * point) + translation;
  }
  // Transforms a camera pose cam_from_source into cam_from_target.
  Rigid3d TransformPose(const Rigid3d& cam_from_source) const;
  Sim3d Inverse() const;
};

// Least-squares similarity (Umeyama) mapping src onto dst; needs >= 3 points
// that are not collinear. Returns false when the problem is degenerate.
bool EstimateSim3d(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                   Sim3d* target_from_source);

}  // namespace densesfm
