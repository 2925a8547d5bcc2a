#include "densesfm/eval/intrinsics_eval.h"

#include <algorithm>
#include <map>

namespace densesfm {

double MaxDistortionPx(const Camera& camera) {
  if (!camera.HasDistortion()) return 0.0;
  constexpr int kSteps = 20;
  const double fx = camera.FocalLengthX(), fy = camera.FocalLengthY();
  const double cx = camera.PrincipalPointX(), cy = camera.PrincipalPointY();
  double worst = 0.0;
  for (int i = 0; i <= kSteps; ++i) {
    for (int j = 0; j <= kSteps; ++j) {
      const Eigen::Vector2d xy(static_cast<double>(camera.width) * i / kSteps,
                               static_cast<double>(camera.height) * j / kSteps);
      const Eigen::Vector2d uv = camera.CamFromImg(xy);
      const Eigen::Vector2d pinhole(fx * uv.x() + cx, fy * uv.y() + cy);
      worst = std::max(worst, (pinhole - xy).norm());
    }
  }
  return worst;
}

std::vector<CameraIntrinsicsError> EvaluateIntrinsics(const Reconstruction& gt,
                                                      const Reconstruction& estimate) {
  // Per estimated camera: how many of its images each GT camera holds.
  std::map<camera_t, std::map<camera_t, size_t>> votes;
  for (const auto& [id, image] : estimate.Images()) {
    const Image* gt_image = gt.FindImageWithName(image.name);
    if (gt_image != nullptr) ++votes[image.camera_id][gt_image->camera_id];
  }
  std::vector<CameraIntrinsicsError> errors;
  for (const auto& [camera_id, counts] : votes) {
    const auto best =
        std::max_element(counts.begin(), counts.end(),
                         [](const auto& a, const auto& b) { return a.second < b.second; });
    const Camera& camera = estimate.GetCamera(camera_id);
    const Camera& truth = gt.GetCamera(best->first);
    CameraIntrinsicsError e;
    e.camera_id = camera_id;
    e.model_name = camera.ModelName();
    e.gt_camera_id = truth.camera_id;
    e.gt_model_name = truth.ModelName();
    for (const auto& [gt_camera, n] : counts) e.num_images += n;
    auto percent = [](double value, double reference) {
      return 100.0 * (value - reference) / reference;
    };
    e.focal_x_error_percent = percent(camera.FocalLengthX(), truth.FocalLengthX());
    e.focal_y_error_percent = percent(camera.FocalLengthY(), truth.FocalLengthY());
    e.mean_focal_error_percent = percent(camera.MeanFocalLength(), truth.MeanFocalLength());
    e.principal_point_error_px =
        Eigen::Vector2d(camera.PrincipalPointX() - truth.PrincipalPointX(),
                        camera.PrincipalPointY() - truth.PrincipalPointY());
    for (const int i : camera.ExtraParamsIdxs()) e.extra_params.push_back(camera.params[i]);
    e.max_distortion_px = MaxDistortionPx(camera);
    e.gt_max_distortion_px = MaxDistortionPx(truth);
    errors.push_back(std::move(e));
  }
  return errors;
}

}  // namespace densesfm
