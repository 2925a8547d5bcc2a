#include "densesfm/scene/camera.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <ceres/jet.h>
#include <fmt/format.h>

namespace densesfm {
namespace {

template <size_t N>
std::vector<int> ToVector(const std::array<int, N>& values) {
  return std::vector<int>(values.begin(), values.end());
}

}  // namespace

bool IsSupportedCameraModel(int model_id) { return model_id >= 0 && model_id <= 6; }

std::string CameraModelIdToName(CameraModelId id) {
  if (!IsSupportedCameraModel(static_cast<int>(id))) return "INVALID";
  return VisitCameraModel(id, [](auto model) { return std::string(decltype(model)::kName); });
}

CameraModelId CameraModelNameToId(std::string_view name) {
  for (int id = 0; id <= 6; ++id) {
    const auto model_id = static_cast<CameraModelId>(id);
    if (CameraModelIdToName(model_id) == name) return model_id;
  }
  return CameraModelId::kInvalid;
}

int CameraModelNumParams(CameraModelId id) {
  if (!IsSupportedCameraModel(static_cast<int>(id))) return -1;
  return VisitCameraModel(id, [](auto model) { return decltype(model)::kNumParams; });
}

Camera Camera::Create(camera_t camera_id, CameraModelId model_id, double focal_length,
                      uint64_t width, uint64_t height) {
  Camera camera;
  camera.camera_id = camera_id;
  camera.model_id = model_id;
  camera.width = width;
  camera.height = height;
  camera.params.assign(static_cast<size_t>(CameraModelNumParams(model_id)), 0.0);
  for (int idx : camera.FocalLengthIdxs()) camera.params[idx] = focal_length;
  const auto pp = camera.PrincipalPointIdxs();
  camera.params[pp[0]] = static_cast<double>(width) / 2.0;
  camera.params[pp[1]] = static_cast<double>(height) / 2.0;
  return camera;
}

std::vector<int> Camera::FocalLengthIdxs() const {
  return VisitCameraModel(model_id, [](auto m) { return ToVector(decltype(m)::kFocalIdxs); });
}
std::vector<int> Camera::PrincipalPointIdxs() const {
  return VisitCameraModel(model_id,
                          [](auto m) { return ToVector(decltype(m)::kPrincipalPointIdxs); });
}
std::vector<int> Camera::ExtraParamsIdxs() const {
  return VisitCameraModel(model_id, [](auto m) { return ToVector(decltype(m)::kExtraIdxs); });
}
std::string Camera::ParamsInfo() const {
  return VisitCameraModel(model_id, [](auto m) { return std::string(decltype(m)::kParamsInfo); });
}

double Camera::FocalLengthX() const { return params.at(FocalLengthIdxs().front()); }
double Camera::FocalLengthY() const { return params.at(FocalLengthIdxs().back()); }
double Camera::MeanFocalLength() const { return 0.5 * (FocalLengthX() + FocalLengthY()); }
double Camera::PrincipalPointX() const { return params.at(PrincipalPointIdxs()[0]); }
double Camera::PrincipalPointY() const { return params.at(PrincipalPointIdxs()[1]); }

bool Camera::HasDistortion() const {
  for (int idx : ExtraParamsIdxs()) {
    if (params.at(idx) != 0.0) return true;
  }
  return false;
}

Eigen::Matrix3d Camera::CalibrationMatrix() const {
  Eigen::Matrix3d k = Eigen::Matrix3d::Identity();
  k(0, 0) = FocalLengthX();
  k(1, 1) = FocalLengthY();
  k(0, 2) = PrincipalPointX();
  k(1, 2) = PrincipalPointY();
  return k;
}

bool Camera::VerifyParams() const {
  if (!IsSupportedCameraModel(static_cast<int>(model_id))) return false;
  if (static_cast<int>(params.size()) != CameraModelNumParams(model_id)) return false;
  return std::all_of(params.begin(), params.end(), [](double p) { return std::isfinite(p); });
}

Eigen::Vector2d Camera::ImgFromCam(const Eigen::Vector2d& uv) const {
  Eigen::Vector2d xy;
  VisitCameraModel(model_id, [&](auto model) {
    densesfm::ImgFromCam<decltype(model)>(params.data(), uv.x(), uv.y(), &xy.x(), &xy.y());
  });
  return xy;
}

Eigen::Vector2d Camera::CamFromImg(const Eigen::Vector2d& xy) const {
  const Eigen::Vector2d distorted((xy.x() - PrincipalPointX()) / FocalLengthX(),
                                  (xy.y() - PrincipalPointY()) / FocalLengthY());
  if (!HasDistortion()) return distorted;
  // Solve uv + d(uv) = distorted with Newton steps on a numeric Jacobian.
  const std::vector<int> extra_idxs = ExtraParamsIdxs();
  const double* extra = params.data() + extra_idxs.front();
  const auto residual = [&](const Eigen::Vector2d& uv) {
    Eigen::Vector2d d;
    VisitCameraModel(model_id, [&](auto model) {
      decltype(model)::Distortion(extra, uv.x(), uv.y(), &d.x(), &d.y());
    });
    return Eigen::Vector2d(uv + d - distorted);
  };
  Eigen::Vector2d uv = distorted;
  constexpr int kMaxIterations = 100;
  for (int iter = 0; iter < kMaxIterations; ++iter) {
    const Eigen::Vector2d r = residual(uv);
    if (r.squaredNorm() < 1e-28) break;
    Eigen::Matrix2d jacobian;
    const double h = 1e-7 * std::max(1.0, uv.norm());
    for (int k = 0; k < 2; ++k) {
      Eigen::Vector2d step = uv;
      step[k] += h;
      jacobian.col(k) = (residual(step) - r) / h;
    }
    const Eigen::Vector2d delta = jacobian.partialPivLu().solve(r);
    if (!delta.allFinite()) break;
    uv -= delta;
  }
  return uv;
}

void Camera::ImgFromCamJacobian(const Eigen::Vector2d& uv, Eigen::Matrix2d* d_uv,
                                Eigen::Matrix<double, 2, Eigen::Dynamic>* d_params) const {
  constexpr int kMaxParams = 12;
  using Jet = ceres::Jet<double, kMaxParams + 2>;
  const int num_params = static_cast<int>(params.size());
  std::vector<Jet> jet_params(params.size());
  for (int i = 0; i < num_params; ++i) jet_params[i] = Jet(params[i], i + 2);
  const Jet u(uv.x(), 0), v(uv.y(), 1);
  Jet x, y;
  VisitCameraModel(model_id, [&](auto model) {
    densesfm::ImgFromCam<decltype(model)>(jet_params.data(), u, v, &x, &y);
  });
  if (d_uv != nullptr) *d_uv << x.v[0], x.v[1], y.v[0], y.v[1];
  if (d_params != nullptr) {
    d_params->resize(2, num_params);
    for (int i = 0; i < num_params; ++i) {
      (*d_params)(0, i) = x.v[i + 2];
      (*d_params)(1, i) = y.v[i + 2];
    }
  }
}

bool Camera::ProjectPoint(const Eigen::Vector3d& point_in_cam, Eigen::Vector2d* xy) const {
  if (!(point_in_cam.z() > 1e-12)) return false;
  *xy = ImgFromCam(point_in_cam.hnormalized());
  return xy->allFinite();
}

}  // namespace densesfm
