#include "densesfm/scene/camera.h"

#include <gtest/gtest.h>

namespace densesfm {
namespace {

Camera MakeCamera(CameraModelId id) {
  Camera camera = Camera::Create(1, id, 500.0, 640, 480);
  // Non-trivial distortion wherever the model has some.
  const std::vector<double> extra = {-0.12, 0.03, 0.001, -0.0015, 0.002, 0.01, -0.004, 0.0005};
  const auto idxs = camera.ExtraParamsIdxs();
  for (size_t i = 0; i < idxs.size(); ++i) camera.params[idxs[i]] = extra[i];
  if (camera.FocalLengthIdxs().size() == 2) camera.params[camera.FocalLengthIdxs()[1]] = 510.0;
  return camera;
}

class CameraModelTest : public ::testing::TestWithParam<CameraModelId> {};

TEST_P(CameraModelTest, NameAndParamsRoundTrip) {
  const Camera camera = MakeCamera(GetParam());
  EXPECT_EQ(CameraModelNameToId(camera.ModelName()), GetParam());
  EXPECT_TRUE(camera.VerifyParams());
  EXPECT_EQ(static_cast<int>(camera.params.size()), CameraModelNumParams(GetParam()));
}

TEST_P(CameraModelTest, CamFromImgInvertsImgFromCam) {
  const Camera camera = MakeCamera(GetParam());
  for (double u = -0.5; u <= 0.5; u += 0.1) {
    for (double v = -0.4; v <= 0.4; v += 0.1) {
      const Eigen::Vector2d uv(u, v);
      const Eigen::Vector2d xy = camera.ImgFromCam(uv);
      EXPECT_LT((camera.CamFromImg(xy) - uv).norm(), 1e-9) << camera.ModelName();
    }
  }
}

TEST_P(CameraModelTest, JacobianMatchesFiniteDifferences) {
  const Camera camera = MakeCamera(GetParam());
  const Eigen::Vector2d uv(0.21, -0.17);
  Eigen::Matrix2d d_uv;
  Eigen::Matrix<double, 2, Eigen::Dynamic> d_params;
  camera.ImgFromCamJacobian(uv, &d_uv, &d_params);
  constexpr double kStep = 1e-6;
  for (int k = 0; k < 2; ++k) {
    Eigen::Vector2d plus = uv, minus = uv;
    plus[k] += kStep;
    minus[k] -= kStep;
    const Eigen::Vector2d numeric =
        (camera.ImgFromCam(plus) - camera.ImgFromCam(minus)) / (2 * kStep);
    EXPECT_LT((numeric - d_uv.col(k)).norm(), 1e-4);
  }
  for (size_t p = 0; p < camera.params.size(); ++p) {
    Camera plus = camera, minus = camera;
    plus.params[p] += kStep;
    minus.params[p] -= kStep;
    const Eigen::Vector2d numeric = (plus.ImgFromCam(uv) - minus.ImgFromCam(uv)) / (2 * kStep);
    EXPECT_LT((numeric - d_params.col(static_cast<Eigen::Index>(p))).norm(), 1e-4)
        << camera.ModelName() << " param " << p;
  }
}

INSTANTIATE_TEST_SUITE_P(AllModels, CameraModelTest,
                         ::testing::Values(CameraModelId::kSimplePinhole, CameraModelId::kPinhole,
                                           CameraModelId::kSimpleRadial, CameraModelId::kRadial,
                                           CameraModelId::kOpenCV, CameraModelId::kOpenCVFisheye,
                                           CameraModelId::kFullOpenCV),
                         [](const auto& info) { return CameraModelIdToName(info.param); });

TEST(Camera, PixelConventionIsColmaps) {
  // The optical axis hits the principal point; with cx = W/2 that is the
  // image centre in the corner convention (top-left pixel centre at 0.5).
  const Camera camera = Camera::Create(1, CameraModelId::kPinhole, 100.0, 4, 2);
  const Eigen::Vector2d xy = camera.ImgFromCam(Eigen::Vector2d::Zero());
  EXPECT_DOUBLE_EQ(xy.x(), 2.0);
  EXPECT_DOUBLE_EQ(xy.y(), 1.0);
  Eigen::Vector2d projected;
  EXPECT_FALSE(camera.ProjectPoint(Eigen::Vector3d(0, 0, -1), &projected));
}

TEST(Camera, UnknownModelNames) {
  EXPECT_EQ(CameraModelNameToId("FOO"), CameraModelId::kInvalid);
  EXPECT_FALSE(IsSupportedCameraModel(11));
}

}  // namespace
}  // namespace densesfm
