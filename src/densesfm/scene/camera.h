#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/camera_models.h"
#include "densesfm/scene/types.h"

namespace densesfm {

struct Camera {
  camera_t camera_id = kInvalidCameraId;
  CameraModelId model_id = CameraModelId::kInvalid;
  uint64_t width = 0;
  uint64_t height = 0;
  std::vector<double> params;

  // A camera with the given focal length, principal point at the image centre
  // and zero distortion.
  static Camera Create(camera_t camera_id, CameraModelId model_id, double focal_length,
                       uint64_t width, uint64_t height);

  std::string ModelName() const { return CameraModelIdToName(model_id); }
  double MeanFocalLength() const;
  double FocalLengthX() const;
  double FocalLengthY() const;
  double PrincipalPointX() const;
  double PrincipalPointY() const;
  std::vector<int> FocalLengthIdxs() const;
  std::vector<int> PrincipalPointIdxs() const;
  std::vector<int> ExtraParamsIdxs() const;
  bool HasDistortion() const;  // Any non-zero extra parameter.
  // Pinhole K (focal lengths and principal point, distortion ignored).
  Eigen::Matrix3d CalibrationMatrix() const;
  // Number of params matches the model and all are finite.
  bool VerifyParams() const;
  // "fx, fy, cx, cy" etc.
  std::string ParamsInfo() const;

  // Normalised camera coordinates (X/Z, Y/Z) -> pixels (COLMAP convention).
  Eigen::Vector2d ImgFromCam(const Eigen::Vector2d& uv) const;
  // Pixels -> normalised camera coordinates; distortion is inverted by Newton
  // iterations, accurate to ~1e-10 inside the valid image region.
  Eigen::Vector2d CamFromImg(const Eigen::Vector2d& xy) const;
  // Jacobians of ImgFromCam with respect to (u, v) and to the parameters.
  void ImgFromCamJacobian(const Eigen::Vector2d& uv, Eigen::Matrix2d* d_uv,
                          Eigen::Matrix<double, 2, Eigen::Dynamic>* d_params) const;
  // Projects a point in camera coordinates; false when it is behind the camera.
  bool ProjectPoint(const Eigen::Vector3d& point_in_cam, Eigen::Vector2d* xy) const;
};

}  // namespace densesfm
