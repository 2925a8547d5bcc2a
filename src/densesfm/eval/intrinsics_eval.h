#pragma once
// Each estimated camera's intrinsics against the ground-truth camera of the
// same images: focal-length and principal-point errors and how far the
// estimated distortion moves pixels (on undistorted ground truth that is the
// whole distortion error).

#include <string>
#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/reconstruction.h"

namespace densesfm {

struct CameraIntrinsicsError {
  camera_t camera_id = kInvalidCameraId;
  std::string model_name;
  camera_t gt_camera_id = kInvalidCameraId;
  std::string gt_model_name;
  size_t num_images = 0;  // The camera's images that the ground truth has.
  // 100 (estimate - GT) / GT of fx, fy and of the mean of both.
  double focal_x_error_percent = 0.0;
  double focal_y_error_percent = 0.0;
  double mean_focal_error_percent = 0.0;
  Eigen::Vector2d principal_point_error_px = Eigen::Vector2d::Zero();  // Estimate - GT.
  std::vector<double> extra_params;                                    // As estimated.
  // Largest displacement, over a 21 x 21 grid spanning the image, between the
  // estimated camera's projection of a pixel's ray and its distortion-free
  // projection with the same focal lengths and principal point.
  double max_distortion_px = 0.0;
  double gt_max_distortion_px = 0.0;  // The same for the GT camera.
};

// One entry per estimated camera with at least one image in the ground truth
// (images matched by name); the GT camera is that of most of those images.
std::vector<CameraIntrinsicsError> EvaluateIntrinsics(const Reconstruction& gt,
                                                      const Reconstruction& estimate);

// The distortion measure above for one camera.
double MaxDistortionPx(const Camera& camera);

}  // namespace densesfm
