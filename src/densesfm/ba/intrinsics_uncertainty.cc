#include "densesfm/ba/intrinsics_uncertainty.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <unordered_map>

#include <Eigen/Dense>

#include "densesfm/ba/robust_loss.h"
#include "densesfm/util/error.h"
#include "densesfm/util/threads.h"

namespace densesfm {
namespace {

// The loss's derivative rho'(s) at squared residual norm s: the weight of the
// observation in the Gauss-Newton information (1 without a loss).
double RobustWeight(const ceres::LossFunction* loss, double squared_norm) {
  if (loss == nullptr) return 1.0;
  double rho[3];
  loss->Evaluate(squared_norm, rho);
  return rho[1];
}

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

// Column layout of the reduced system: 6 per image (rotation, translation),
// then every camera's parameters.
struct Layout {
  std::unordered_map<image_t, int> pose_column;
  std::unordered_map<camera_t, int> camera_column;
  int size = 0;
};

Layout MakeLayout(const Reconstruction& model) {
  Layout layout;
  for (const auto& [id, image] : model.Images()) {
    layout.pose_column[id] = layout.size;
    layout.size += 6;
  }
  for (const auto& [id, camera] : model.Cameras()) {
    layout.camera_column[id] = layout.size;
    layout.size += static_cast<int>(camera.params.size());
  }
  return layout;
}

// One observation's Jacobians and weighted residual.
struct Linearised {
  Eigen::Matrix<double, 2, 6> pose;
  Eigen::Matrix<double, 2, 3> point;
  Eigen::Matrix<double, 2, Eigen::Dynamic> intrinsics;
  double weight = 0.0;
  double weighted_squared_residual = 0.0;
  int pose_column = 0, camera_column = 0;
};

bool Linearise(const ceres::LossFunction* loss, const Reconstruction& model, const Layout& layout,
               const Point3D& point, const TrackElement& element, Linearised* out) {
  const Image& image = model.GetImage(element.image_id);
  const Camera& camera = model.CameraOf(image);
  const Eigen::Vector3d rotated = image.cam_from_world.rotation * point.xyz;
  const Eigen::Vector3d p = rotated + image.cam_from_world.translation;
  if (!(p.z() > 1e-12)) return false;
  const Eigen::Vector2d uv = p.hnormalized();
  Eigen::Matrix2d d_uv;
  camera.ImgFromCamJacobian(uv, &d_uv, &out->intrinsics);
  Eigen::Matrix<double, 2, 3> d_p;
  d_p << 1.0 / p.z(), 0.0, -p.x() / (p.z() * p.z()), 0.0, 1.0 / p.z(), -p.y() / (p.z() * p.z());
  const Eigen::Matrix<double, 2, 3> d_cam = d_uv * d_p;
  out->pose.leftCols<3>() = -d_cam * Skew(rotated);
  out->pose.rightCols<3>() = d_cam;
  out->point = d_cam * image.cam_from_world.rotation.toRotationMatrix();
  const Eigen::Vector2d residual =
      camera.ImgFromCam(uv) - image.points2D.at(element.point2D_idx).xy;
  const double s = residual.squaredNorm();
  out->weight = RobustWeight(loss, s);
  out->weighted_squared_residual = out->weight * s;
  out->pose_column = layout.pose_column.at(element.image_id);
  out->camera_column = layout.camera_column.at(image.camera_id);
  return true;
}

// Adds one point's Schur complement, H_cc - H_cp H_pp^-1 H_pc, to `reduced`.
void AddPointComplement(const std::vector<Linearised>& obs, Eigen::MatrixXd* reduced) {
  // Local columns: each observation's pose, then each distinct camera.
  std::vector<int> global;
  std::vector<int> camera_local(obs.size());
  for (const Linearised& o : obs) {
    for (int k = 0; k < 6; ++k) global.push_back(o.pose_column + k);
  }
  std::vector<std::pair<int, int>> cameras;  // (global column, local column)
  for (size_t i = 0; i < obs.size(); ++i) {
    const auto it = std::find_if(cameras.begin(), cameras.end(),
                                 [&](const auto& c) { return c.first == obs[i].camera_column; });
    if (it != cameras.end()) {
      camera_local[i] = it->second;
      continue;
    }
    camera_local[i] = static_cast<int>(global.size());
    cameras.push_back({obs[i].camera_column, camera_local[i]});
    for (int k = 0; k < obs[i].intrinsics.cols(); ++k) global.push_back(obs[i].camera_column + k);
  }
  const int m = static_cast<int>(global.size());
  Eigen::MatrixXd rows = Eigen::MatrixXd::Zero(2 * static_cast<int>(obs.size()), m);
  Eigen::MatrixXd point_rows(2 * static_cast<int>(obs.size()), 3);
  for (size_t i = 0; i < obs.size(); ++i) {
    const double w = std::sqrt(obs[i].weight);
    const int r = 2 * static_cast<int>(i);
    rows.block(r, 6 * static_cast<int>(i), 2, 6) = w * obs[i].pose;
    rows.block(r, camera_local[i], 2, obs[i].intrinsics.cols()) = w * obs[i].intrinsics;
    point_rows.block(r, 0, 2, 3) = w * obs[i].point;
  }
  const Eigen::Matrix3d h_pp = point_rows.transpose() * point_rows;
  const Eigen::LDLT<Eigen::Matrix3d> h_pp_ldlt(h_pp);
  if (h_pp_ldlt.info() != Eigen::Success || !(h_pp.determinant() > 0.0)) return;
  const Eigen::MatrixXd h_pc = point_rows.transpose() * rows;  // 3 x m
  const Eigen::MatrixXd local = rows.transpose() * rows - h_pc.transpose() * h_pp_ldlt.solve(h_pc);
  for (int a = 0; a < m; ++a) {
    for (int b = 0; b < m; ++b) (*reduced)(global[a], global[b]) += local(a, b);
  }
}

}  // namespace

void IntrinsicsUncertaintyOptions::Check() const {
  DENSESFM_CHECK_OPTION("intrinsics uncertainty", loss_scale > 0.0);
  DENSESFM_CHECK_OPTION("intrinsics uncertainty", max_images >= 2);
}

const CameraIntrinsicsUncertainty* IntrinsicsUncertainty::Find(camera_t camera_id) const {
  for (const CameraIntrinsicsUncertainty& c : cameras) {
    if (c.camera_id == camera_id) return &c;
  }
  return nullptr;
}

IntrinsicsUncertainty EstimateIntrinsicsUncertainty(const IntrinsicsUncertaintyOptions& options,
                                                    const Reconstruction& model) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  IntrinsicsUncertainty result;
  if (model.Images().size() < 2 || model.Images().size() > options.max_images) return result;
  const Layout layout = MakeLayout(model);
  const std::unique_ptr<ceres::LossFunction> loss(
      ba_internal::MakeLoss(options.loss, options.loss_scale));
  std::vector<point3D_t> point_ids;
  for (const auto& [id, point] : model.Points3D()) {
    if (point.track.size() >= 2) point_ids.push_back(id);
  }
  const int threads = ResolveThreadCount(options.num_threads);
  std::vector<Eigen::MatrixXd> reduced(static_cast<size_t>(threads));
  std::vector<double> weighted_residuals(static_cast<size_t>(threads), 0.0);
  std::vector<size_t> observations(static_cast<size_t>(threads), 0);
  std::unordered_map<camera_t, size_t> camera_observations;
  for (const point3D_t id : point_ids) {
    for (const TrackElement& el : model.GetPoint3D(id).track) {
      ++camera_observations[model.GetImage(el.image_id).camera_id];
    }
  }
#pragma omp parallel num_threads(threads)
  {
    const int t = omp_get_thread_num();
    reduced[t] = Eigen::MatrixXd::Zero(layout.size, layout.size);
    std::vector<Linearised> obs;
#pragma omp for schedule(dynamic, 256)
    for (size_t i = 0; i < point_ids.size(); ++i) {
      const Point3D& point = model.GetPoint3D(point_ids[i]);
      obs.clear();
      for (const TrackElement& el : point.track) {
        Linearised o;
        if (!Linearise(loss.get(), model, layout, point, el, &o)) continue;
        weighted_residuals[t] += o.weighted_squared_residual;
        ++observations[t];
        obs.push_back(std::move(o));
      }
      if (obs.size() >= 2) AddPointComplement(obs, &reduced[t]);
    }
  }
  for (int t = 1; t < threads; ++t) reduced[0] += reduced[t];
  for (int t = 0; t < threads; ++t) {
    result.num_observations += observations[t];
    if (t > 0) weighted_residuals[0] += weighted_residuals[t];
  }
  result.num_points = point_ids.size();
  const double num_unknowns = 3.0 * static_cast<double>(point_ids.size()) + layout.size - 7.0;
  const double dof = 2.0 * static_cast<double>(result.num_observations) - num_unknowns;
  if (dof <= 0.0) return result;
  result.residual_sigma_px = std::sqrt(weighted_residuals[0] / dof);

  // Jacobi scaling, then the pseudo-inverse without the gauge's seven
  // directions (the smallest eigenvalues) and unobserved columns.
  const Eigen::MatrixXd& s = reduced[0];
  Eigen::VectorXd scale(layout.size);
  for (int i = 0; i < layout.size; ++i) scale(i) = s(i, i) > 0.0 ? 1.0 / std::sqrt(s(i, i)) : 0.0;
  const Eigen::MatrixXd scaled = scale.asDiagonal() * s * scale.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(scaled);
  if (eigen.info() != Eigen::Success) return result;
  const Eigen::VectorXd& values = eigen.eigenvalues();  // Ascending.
  const int num_unobserved = static_cast<int>((scale.array() == 0.0).count());
  const int skip = 7 + num_unobserved;
  Eigen::VectorXd inverse_values = Eigen::VectorXd::Zero(layout.size);
  for (int i = skip; i < layout.size; ++i) {
    if (values(i) > 1e-14 * values(layout.size - 1)) inverse_values(i) = 1.0 / values(i);
  }
  const double variance = result.residual_sigma_px * result.residual_sigma_px;
  for (const auto& [camera_id, column] : layout.camera_column) {
    const Camera& camera = model.GetCamera(camera_id);
    const auto count = camera_observations.find(camera_id);
    if (count == camera_observations.end()) continue;
    CameraIntrinsicsUncertainty c;
    c.camera_id = camera_id;
    c.num_observations = count->second;
    for (size_t k = 0; k < camera.params.size(); ++k) {
      const int col = column + static_cast<int>(k);
      const Eigen::VectorXd row = eigen.eigenvectors().row(col).transpose();
      const double scaled_variance = row.cwiseProduct(row).dot(inverse_values);
      c.sigma.push_back(scale(col) > 0.0 ? std::sqrt(variance * scaled_variance) * scale(col)
                                         : std::numeric_limits<double>::infinity());
    }
    for (const int k : camera.PrincipalPointIdxs()) {
      c.principal_point_sigma_px = std::max(c.principal_point_sigma_px, c.sigma[k]);
    }
    for (const int k : camera.FocalLengthIdxs()) {
      c.focal_sigma_percent =
          std::max(c.focal_sigma_percent, 100.0 * c.sigma[k] / camera.params[k]);
    }
    result.cameras.push_back(std::move(c));
  }
  std::sort(result.cameras.begin(), result.cameras.end(),
            [](const auto& a, const auto& b) { return a.camera_id < b.camera_id; });
  result.computed = true;
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace densesfm
