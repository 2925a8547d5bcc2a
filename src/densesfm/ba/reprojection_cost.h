#pragma once
// The pixel residual of one observation for bundle adjustment, with the
// parameter blocks pose (unit quaternion x, y, z, w, then translation),
// point and camera parameters. Internal to densesfm_ba; in a header so the
// test can compare the two implementations.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <ceres/ceres.h>

#include "densesfm/scene/camera_models.h"

namespace densesfm::ba_internal {

// One parameter block per pose. Ceres' Schur eliminator updates (and locks)
// one cell per pair of camera-side blocks a point sees; a single pose block
// instead of rotation + translation cuts those pairs about 3x on long tracks.
constexpr int kPoseSize = 7;

// Automatic differentiation through the whole residual: the reference the
// analytic version is tested against.
template <typename Model>
struct AutoDiffReprojectionCost {
  explicit AutoDiffReprojectionCost(const Eigen::Vector2d& observed) : observed(observed) {}

  template <typename T>
  bool operator()(const T* pose, const T* point, const T* params, T* residual) const {
    const Eigen::Map<const Eigen::Quaternion<T>> rotation(pose);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> translation(pose + 4);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> xyz(point);
    const Eigen::Matrix<T, 3, 1> in_cam = rotation * xyz + translation;
    T x, y;
    ImgFromCam<Model>(params, in_cam[0] / in_cam[2], in_cam[1] / in_cam[2], &x, &y);
    residual[0] = x - T(observed.x());
    residual[1] = y - T(observed.y());
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector2d& observed) {
    return new ceres::AutoDiffCostFunction<AutoDiffReprojectionCost, 2, kPoseSize, 3,
                                           Model::kNumParams>(
        new AutoDiffReprojectionCost(observed));
  }

  Eigen::Vector2d observed;
};

inline Eigen::Matrix3d Skew(const Eigen::Vector3d& a) {
  Eigen::Matrix3d m;
  m << 0.0, -a.z(), a.y(), a.z(), 0.0, -a.x(), -a.y(), a.x(), 0.0;
  return m;
}

// The same residual with the rotation and projection differentiated by hand
// and only the camera model (a handful of parameters) by dual numbers: the
// 14-dimensional dual numbers through the rotation were most of the time
// Ceres spent evaluating (docs/BENCHMARKS.md, "Refinement").
template <typename Model>
class ReprojectionCost final : public ceres::SizedCostFunction<2, kPoseSize, 3, Model::kNumParams> {
 public:
  explicit ReprojectionCost(const Eigen::Vector2d& observed) : observed_(observed) {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const double* pose = parameters[0];
    const Eigen::Map<const Eigen::Vector3d> axis(pose);  // Quaternion's vector part.
    const double w = pose[3];
    const Eigen::Map<const Eigen::Vector3d> translation(pose + 4);
    const Eigen::Map<const Eigen::Vector3d> xyz(parameters[1]);
    // Eigen's rotation of a vector by a unit quaternion: X + w u + axis x u,
    // u = 2 axis x X.
    const Eigen::Vector3d twice_cross = 2.0 * axis.cross(xyz);
    const Eigen::Vector3d in_cam = xyz + w * twice_cross + axis.cross(twice_cross) + translation;
    const double inv_z = 1.0 / in_cam.z();
    const double u = in_cam.x() * inv_z;
    const double v = in_cam.y() * inv_z;

    using Dual = ceres::Jet<double, 2 + Model::kNumParams>;
    Dual params[Model::kNumParams];
    for (int i = 0; i < Model::kNumParams; ++i) params[i] = Dual(parameters[2][i], 2 + i);
    Dual x, y;
    ImgFromCam<Model>(params, Dual(u, 0), Dual(v, 1), &x, &y);
    residuals[0] = x.a - observed_.x();
    residuals[1] = y.a - observed_.y();
    if (jacobians == nullptr) return true;

    Eigen::Matrix<double, 2, 2> d_pixel_d_uv;
    d_pixel_d_uv << x.v[0], x.v[1], y.v[0], y.v[1];
    Eigen::Matrix<double, 2, 3> d_uv_d_cam;
    d_uv_d_cam << inv_z, 0.0, -u * inv_z, 0.0, inv_z, -v * inv_z;
    const Eigen::Matrix<double, 2, 3> d_pixel_d_cam = d_pixel_d_uv * d_uv_d_cam;
    const Eigen::Matrix3d skew_axis = Skew(axis);
    if (jacobians[0] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 2, kPoseSize, Eigen::RowMajor>> jacobian(jacobians[0]);
      const Eigen::Matrix3d skew_xyz = Skew(xyz);
      const Eigen::Matrix3d d_cam_d_axis =
          -2.0 * w * skew_xyz - Skew(twice_cross) - 2.0 * skew_axis * skew_xyz;
      jacobian.template leftCols<3>() = d_pixel_d_cam * d_cam_d_axis;
      jacobian.col(3) = d_pixel_d_cam * twice_cross;
      jacobian.template rightCols<3>() = d_pixel_d_cam;
    }
    if (jacobians[1] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>> jacobian(jacobians[1]);
      const Eigen::Matrix3d d_cam_d_xyz =
          Eigen::Matrix3d::Identity() + 2.0 * w * skew_axis + 2.0 * skew_axis * skew_axis;
      jacobian = d_pixel_d_cam * d_cam_d_xyz;
    }
    if (jacobians[2] != nullptr) {
      Eigen::Map<Eigen::Matrix<double, 2, Model::kNumParams, Eigen::RowMajor>> jacobian(
          jacobians[2]);
      jacobian.row(0) = x.v.template tail<Model::kNumParams>().transpose();
      jacobian.row(1) = y.v.template tail<Model::kNumParams>().transpose();
    }
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector2d& observed) {
    return new ReprojectionCost(observed);
  }

 private:
  Eigen::Vector2d observed_;
};

}  // namespace densesfm::ba_internal
