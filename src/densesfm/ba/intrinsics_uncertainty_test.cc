#include "densesfm/ba/intrinsics_uncertainty.h"

#include <cmath>
#include <random>

#include <Eigen/Dense>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "densesfm/testing/testing.h"

namespace densesfm {
namespace {

struct SceneOptions {
  int num_images = 6;
  int num_points = 60;
  double focal = 600.0;   // On 800 x 600 images.
  double distance = 6.0;  // Of the camera ring from the cube's centre.
  double noise_px = 0.5;  // Gaussian noise of every observation.
  uint64_t seed = 3;
};

// Points in a unit cube seen by an inward-looking ring of SIMPLE_RADIAL
// cameras, observations with pixel noise.
Reconstruction MakeScene(const SceneOptions& options) {
  Reconstruction rec;
  Camera camera = Camera::Create(1, CameraModelId::kSimpleRadial, options.focal, 800, 600);
  camera.params[1] += 7.0;  // The principal point off centre.
  camera.params[2] -= 4.0;
  rec.AddCamera(camera);
  for (int i = 0; i < options.num_images; ++i) {
    const double angle = 1.2 * i / options.num_images;  // Spread over about 70 degrees.
    const Eigen::Vector3d centre(options.distance * std::cos(angle),
                                 options.distance * std::sin(angle), 0.3 * std::cos(3 * angle));
    Image image;
    image.image_id = static_cast<image_t>(i + 1);
    image.name = "img" + std::to_string(i);
    image.camera_id = 1;
    image.cam_from_world = LookAt(centre, Eigen::Vector3d::Zero());
    rec.AddImage(image);
  }
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, options.noise_px);
  for (int p = 0; p < options.num_points; ++p) {
    const Eigen::Vector3d xyz(uniform(rng), uniform(rng), uniform(rng));
    std::vector<TrackElement> track;
    for (const auto& [image_id, unused] : rec.Images()) {
      Image& image = rec.GetImage(image_id);
      Eigen::Vector2d xy;
      if (!rec.GetCamera(1).ProjectPoint(image.cam_from_world * xyz, &xy)) continue;
      Point2D p2;
      p2.xy = xy + Eigen::Vector2d(noise(rng), noise(rng));
      image.points2D.push_back(p2);
      track.push_back({image_id, static_cast<point2D_t>(image.points2D.size() - 1)});
    }
    if (track.size() >= 2) rec.AddPoint3D(xyz, track);
  }
  return rec;
}

// Residuals of every observation for the model moved by `delta` (per image:
// rotation vector applied on the left, translation; per point: position;
// then the camera's parameters), in a fixed order.
Eigen::VectorXd Residuals(const Reconstruction& model, const Eigen::VectorXd& delta) {
  std::vector<double> r;
  const int num_images = static_cast<int>(model.Images().size());
  const int camera_offset = 6 * num_images + 3 * static_cast<int>(model.Points3D().size());
  Camera camera = model.GetCamera(1);
  for (size_t k = 0; k < camera.params.size(); ++k) camera.params[k] += delta(camera_offset + k);
  int p = 0;
  for (const auto& [point_id, point] : model.Points3D()) {
    const Eigen::Vector3d xyz = point.xyz + delta.segment<3>(6 * num_images + 3 * p);
    for (const TrackElement& el : point.track) {
      const Image& image = model.GetImage(el.image_id);
      const int i = static_cast<int>(el.image_id) - 1;
      const Eigen::Vector3d w = delta.segment<3>(6 * i);
      const Eigen::Quaterniond dq(w.norm() > 0 ? Eigen::AngleAxisd(w.norm(), w.normalized())
                                               : Eigen::AngleAxisd::Identity());
      const Eigen::Vector3d in_cam = dq * (image.cam_from_world.rotation * xyz) +
                                     image.cam_from_world.translation + delta.segment<3>(6 * i + 3);
      const Eigen::Vector2d e =
          camera.ImgFromCam(in_cam.hnormalized()) - image.points2D[el.point2D_idx].xy;
      r.push_back(e.x());
      r.push_back(e.y());
    }
    ++p;
  }
  return Eigen::Map<Eigen::VectorXd>(r.data(), static_cast<Eigen::Index>(r.size()));
}

TEST(IntrinsicsUncertainty, MatchesTheFullProblemsPseudoInverse) {
  const Reconstruction model = MakeScene({});
  IntrinsicsUncertaintyOptions options;
  options.loss = BundleAdjustmentOptions::Loss::kTrivial;
  const IntrinsicsUncertainty u = EstimateIntrinsicsUncertainty(options, model);
  ASSERT_TRUE(u.computed);
  ASSERT_EQ(u.cameras.size(), 1u);

  // Every parameter of the problem, by central differences.
  const int n = 6 * static_cast<int>(model.Images().size()) +
                3 * static_cast<int>(model.Points3D().size()) + 4;
  const Eigen::VectorXd r0 = Residuals(model, Eigen::VectorXd::Zero(n));
  Eigen::MatrixXd jacobian(r0.size(), n);
  for (int k = 0; k < n; ++k) {
    Eigen::VectorXd delta = Eigen::VectorXd::Zero(n);
    delta(k) = 1e-6;
    jacobian.col(k) = (Residuals(model, delta) - Residuals(model, -delta)) / 2e-6;
  }
  const Eigen::VectorXd column_scale = jacobian.colwise().norm().cwiseInverse();
  const Eigen::MatrixXd h =
      column_scale.asDiagonal() * (jacobian.transpose() * jacobian) * column_scale.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(h);
  Eigen::VectorXd inverse = Eigen::VectorXd::Zero(n);
  for (int k = 7; k < n; ++k) inverse(k) = 1.0 / eigen.eigenvalues()(k);
  const double variance = r0.squaredNorm() / (static_cast<double>(r0.size()) - (n - 7));
  EXPECT_NEAR(u.residual_sigma_px, std::sqrt(variance), 1e-6 * std::sqrt(variance));
  for (int k = 0; k < 4; ++k) {
    const int col = n - 4 + k;
    const Eigen::VectorXd row = eigen.eigenvectors().row(col).transpose();
    const double sigma =
        std::sqrt(variance * row.cwiseProduct(row).dot(inverse)) * column_scale(col);
    EXPECT_NEAR(u.cameras[0].sigma[k], sigma, 1e-3 * sigma) << "parameter " << k;
  }
  EXPECT_DOUBLE_EQ(u.cameras[0].principal_point_sigma_px,
                   std::max(u.cameras[0].sigma[1], u.cameras[0].sigma[2]));
}

TEST(IntrinsicsUncertainty, NarrowFieldsOfViewLeaveThePrincipalPointOpen) {
  SceneOptions wide;  // The cube fills about half the image width.
  wide.num_points = 3000;
  wide.distance = 2.5;
  SceneOptions narrow = wide;
  narrow.focal = 6000.0;  // The same image footprint from ten times as far.
  narrow.distance = 25.0;
  const IntrinsicsUncertainty a = EstimateIntrinsicsUncertainty({}, MakeScene(wide));
  const IntrinsicsUncertainty b = EstimateIntrinsicsUncertainty({}, MakeScene(narrow));
  ASSERT_TRUE(a.computed && b.computed);
  EXPECT_LT(a.cameras[0].principal_point_sigma_px, 5.0);
  EXPECT_GT(b.cameras[0].principal_point_sigma_px, 100.0 * a.cameras[0].principal_point_sigma_px);
}

TEST(IntrinsicsUncertainty, DeviationsGrowWithTheNoise) {
  SceneOptions quiet;
  quiet.num_points = 200;
  quiet.noise_px = 0.25;
  SceneOptions noisy = quiet;
  noisy.noise_px = 1.0;
  IntrinsicsUncertaintyOptions options;
  options.loss = BundleAdjustmentOptions::Loss::kTrivial;  // Cauchy would down-weight the noisy.
  const IntrinsicsUncertainty a = EstimateIntrinsicsUncertainty(options, MakeScene(quiet));
  const IntrinsicsUncertainty b = EstimateIntrinsicsUncertainty(options, MakeScene(noisy));
  EXPECT_NEAR(b.residual_sigma_px / a.residual_sigma_px, 4.0, 0.6);
  EXPECT_NEAR(b.cameras[0].principal_point_sigma_px / a.cameras[0].principal_point_sigma_px, 4.0,
              0.8);
}

TEST(IntrinsicsUncertainty, TooManyImagesAreNotAnalysed) {
  IntrinsicsUncertaintyOptions options;
  options.max_images = 3;
  EXPECT_FALSE(EstimateIntrinsicsUncertainty(options, MakeScene({})).computed);
}

}  // namespace
}  // namespace densesfm
