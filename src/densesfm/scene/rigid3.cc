#include "densesfm/scene/rigid3.h"

#include <vector>

#include <Eigen/Dense>

namespace densesfm {

Rigid3d Rigid3d::FromMatrix(const Matrix3x4d& matrix) {
  Eigen::Quaterniond q(matrix.leftCols<3>());
  q.normalize();
  return Rigid3d(q, matrix.col(3));
}

Matrix3x4d Rigid3d::ToMatrix() const {
  Matrix3x4d m;
  m.leftCols<3>() = rotation.normalized().toRotationMatrix();
  m.col(3) = translation;
  return m;
}

Rigid3d Rigid3d::Inverse() const {
  const Eigen::Quaterniond inv = rotation.inverse();
  return Rigid3d(inv, -(inv * translation));
}

Rigid3d operator*(const Rigid3d& a, const Rigid3d& b) {
  return Rigid3d((a.rotation * b.rotation).normalized(),
                 a.rotation * b.translation + a.translation);
}

Rigid3d LookAt(const Eigen::Vector3d& centre, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - centre).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d cam_from_world;
  cam_from_world.row(0) = x;
  cam_from_world.row(1) = y;
  cam_from_world.row(2) = z;
  const Eigen::Quaterniond rotation = Eigen::Quaterniond(cam_from_world).normalized();
  return Rigid3d(rotation, -(rotation * centre));
}

Rigid3d Sim3d::TransformPose(const Rigid3d& cam_from_source) const {
  // x_cam = R_c x_src + t_c, x_src = (R^T (x_tgt - t)) / s
  // => x_cam = R_c R^T x_tgt / s - R_c R^T t / s + t_c; scale the camera frame by s.
  const Eigen::Quaterniond r = (cam_from_source.rotation * rotation.inverse()).normalized();
  const Eigen::Vector3d t = scale * cam_from_source.translation - (r * translation);
  return Rigid3d(r, t);
}

Sim3d Sim3d::Inverse() const {
  Sim3d inv;
  inv.scale = 1.0 / scale;
  inv.rotation = rotation.inverse();
  inv.translation = -(inv.scale * (inv.rotation * translation));
  return inv;
}

bool EstimateSim3d(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                   Sim3d* target_from_source) {
  if (src.size() != dst.size() || src.size() < 3) return false;
  Eigen::Matrix3Xd a(3, src.size()), b(3, dst.size());
  for (size_t i = 0; i < src.size(); ++i) {
    a.col(static_cast<Eigen::Index>(i)) = src[i];
    b.col(static_cast<Eigen::Index>(i)) = dst[i];
  }
  const Eigen::Matrix4d t = Eigen::umeyama(a, b, /*with_scaling=*/true);
  if (!t.allFinite()) return false;
  const Eigen::Matrix3d sr = t.topLeftCorner<3, 3>();
  const double scale = std::cbrt(sr.determinant());
  if (!(scale > 0) || !std::isfinite(scale)) return false;
  target_from_source->scale = scale;
  target_from_source->rotation = Eigen::Quaterniond(sr / scale).normalized();
  target_from_source->translation = t.topRightCorner<3, 1>();
  return true;
}

}  // namespace densesfm
