#include "densesfm/eval/intrinsics_eval.h"

#include <gtest/gtest.h>

#include "densesfm/eval/eval_json.h"

namespace densesfm {
namespace {

Image MakeImage(image_t id, camera_t camera_id, const std::string& name) {
  Image image;
  image.image_id = id;
  image.camera_id = camera_id;
  image.name = name;
  return image;
}

// GT: one PINHOLE camera (fx 1000, fy 1010, principal point (330, 250)) for
// images a, b, c. Estimate: one SIMPLE_RADIAL camera for a, b and an image
// the GT lacks.
void MakeModels(double k1, Reconstruction* gt, Reconstruction* estimate) {
  Camera truth;
  truth.camera_id = 7;
  truth.model_id = CameraModelId::kPinhole;
  truth.width = 640;
  truth.height = 480;
  truth.params = {1000.0, 1010.0, 330.0, 250.0};
  gt->AddCamera(truth);
  for (image_t id = 1; id <= 3; ++id) {
    gt->AddImage(MakeImage(id, 7, std::string(1, static_cast<char>('a' + id - 1))));
  }
  Camera camera = Camera::Create(1, CameraModelId::kSimpleRadial, 1010.0, 640, 480);
  camera.params[3] = k1;  // f, cx = 320, cy = 240, k1.
  estimate->AddCamera(camera);
  estimate->AddImage(MakeImage(1, 1, "a"));
  estimate->AddImage(MakeImage(2, 1, "b"));
  estimate->AddImage(MakeImage(3, 1, "unknown"));
}

TEST(IntrinsicsEval, FocalAndPrincipalPointErrors) {
  Reconstruction gt, estimate;
  MakeModels(0.0, &gt, &estimate);
  const std::vector<CameraIntrinsicsError> errors = EvaluateIntrinsics(gt, estimate);
  ASSERT_EQ(errors.size(), 1u);
  const CameraIntrinsicsError& e = errors[0];
  EXPECT_EQ(e.camera_id, 1u);
  EXPECT_EQ(e.gt_camera_id, 7u);
  EXPECT_EQ(e.model_name, "SIMPLE_RADIAL");
  EXPECT_EQ(e.gt_model_name, "PINHOLE");
  EXPECT_EQ(e.num_images, 2u);
  EXPECT_NEAR(e.focal_x_error_percent, 1.0, 1e-9);
  EXPECT_NEAR(e.focal_y_error_percent, 0.0, 1e-9);
  EXPECT_NEAR(e.mean_focal_error_percent, 100.0 * 5.0 / 1005.0, 1e-9);
  EXPECT_NEAR(e.principal_point_error_px.x(), -10.0, 1e-12);
  EXPECT_NEAR(e.principal_point_error_px.y(), -10.0, 1e-12);
  ASSERT_EQ(e.extra_params.size(), 1u);
  EXPECT_EQ(e.max_distortion_px, 0.0);
  EXPECT_EQ(e.gt_max_distortion_px, 0.0);
  const nlohmann::json j = ToJson(errors);
  ASSERT_EQ(j.size(), 1u);
  EXPECT_NEAR(j[0]["principal_point_error_norm_px"].get<double>(), std::sqrt(200.0), 1e-9);
}

TEST(IntrinsicsEval, DistortionIsMeasuredInPixelsAtTheImageCorners) {
  Reconstruction gt, estimate;
  MakeModels(0.03, &gt, &estimate);
  const CameraIntrinsicsError e = EvaluateIntrinsics(gt, estimate).at(0);
  // The principal point is central, so the corners move most: a corner
  // pixel's ray projects without distortion to f * uv + c.
  const Camera& camera = estimate.GetCamera(1);
  const Eigen::Vector2d corner(0.0, 0.0);
  const Eigen::Vector2d uv = camera.CamFromImg(corner);
  const double expected = (corner - (1010.0 * uv + Eigen::Vector2d(320.0, 240.0))).norm();
  EXPECT_GT(expected, 1.0);
  EXPECT_NEAR(e.max_distortion_px, expected, 1e-6);
  EXPECT_DOUBLE_EQ(e.extra_params.at(0), 0.03);
}

TEST(IntrinsicsEval, CamerasWithoutGroundTruthImagesAreLeftOut) {
  Reconstruction gt, estimate;
  MakeModels(0.0, &gt, &estimate);
  estimate.AddCamera(Camera::Create(2, CameraModelId::kSimplePinhole, 900.0, 640, 480));
  estimate.AddImage(MakeImage(4, 2, "elsewhere"));
  EXPECT_EQ(EvaluateIntrinsics(gt, estimate).size(), 1u);
}

}  // namespace
}  // namespace densesfm
