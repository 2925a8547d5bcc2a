#include "densesfm/ba/reprojection_cost.h"

#include <memory>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace densesfm::ba_internal {
namespace {

// Residuals and Jacobians of the analytic cost equal automatic
// differentiation of the same formula, for every camera model, at random
// poses (unit and non-unit quaternions), points in front of the camera and
// plausible intrinsics.
template <typename Model>
void ExpectSameAsAutoDiff() {
  SCOPED_TRACE(std::string(Model::kName));
  std::mt19937 rng(7);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<double> pose(kPoseSize);
    Eigen::Map<Eigen::Vector4d> quaternion(pose.data());
    quaternion = Eigen::Vector4d(normal(rng), normal(rng), normal(rng), normal(rng));
    if (trial % 2 == 0) quaternion.normalize();  // The odd trials test the raw formula.
    for (int i = 4; i < kPoseSize; ++i) pose[i] = uniform(rng);
    // A point 3-6 units in front of the camera, expressed in the world.
    const Eigen::Quaterniond rotation = Eigen::Quaterniond(quaternion).normalized();
    const Eigen::Vector3d in_cam(uniform(rng), uniform(rng), 4.5 + 1.5 * uniform(rng));
    const Eigen::Vector3d world =
        rotation.inverse() * (in_cam - Eigen::Map<const Eigen::Vector3d>(pose.data() + 4));
    std::vector<double> point(world.data(), world.data() + 3);
    std::vector<double> params(Model::kNumParams);
    for (int i = 0; i < Model::kNumParams; ++i) params[i] = 0.05 * uniform(rng);
    for (const int idx : Model::kFocalIdxs) params[idx] = 500.0 + 100.0 * uniform(rng);
    params[Model::kPrincipalPointIdxs[0]] = 320.0 + 10.0 * uniform(rng);
    params[Model::kPrincipalPointIdxs[1]] = 240.0 + 10.0 * uniform(rng);
    const Eigen::Vector2d observed(300.0 + 50.0 * uniform(rng), 250.0 + 50.0 * uniform(rng));

    const std::unique_ptr<ceres::CostFunction> analytic(ReprojectionCost<Model>::Create(observed));
    const std::unique_ptr<ceres::CostFunction> automatic(
        AutoDiffReprojectionCost<Model>::Create(observed));
    const double* parameters[] = {pose.data(), point.data(), params.data()};
    const int sizes[] = {kPoseSize, 3, Model::kNumParams};
    double residual_a[2], residual_b[2];
    std::vector<std::vector<double>> jacobian_a(3), jacobian_b(3);
    double* jacobians_a[3];
    double* jacobians_b[3];
    for (int b = 0; b < 3; ++b) {
      jacobian_a[b].assign(2 * sizes[b], 0.0);
      jacobian_b[b].assign(2 * sizes[b], 0.0);
      jacobians_a[b] = jacobian_a[b].data();
      jacobians_b[b] = jacobian_b[b].data();
    }
    ASSERT_TRUE(analytic->Evaluate(parameters, residual_a, jacobians_a));
    ASSERT_TRUE(automatic->Evaluate(parameters, residual_b, jacobians_b));
    for (int r = 0; r < 2; ++r) EXPECT_NEAR(residual_a[r], residual_b[r], 1e-9);
    for (int b = 0; b < 3; ++b) {
      for (size_t k = 0; k < jacobian_a[b].size(); ++k) {
        EXPECT_NEAR(jacobian_a[b][k], jacobian_b[b][k], 1e-9 * (1.0 + std::abs(jacobian_b[b][k])))
            << "block " << b << " entry " << k;
      }
    }
    // Residuals alone (no Jacobians requested) are the same too.
    double residual_only[2];
    ASSERT_TRUE(analytic->Evaluate(parameters, residual_only, nullptr));
    EXPECT_EQ(residual_only[0], residual_a[0]);
    EXPECT_EQ(residual_only[1], residual_a[1]);
  }
}

TEST(ReprojectionCost, AnalyticJacobiansEqualAutomaticDifferentiation) {
  ExpectSameAsAutoDiff<SimplePinholeModel>();
  ExpectSameAsAutoDiff<PinholeModel>();
  ExpectSameAsAutoDiff<SimpleRadialModel>();
  ExpectSameAsAutoDiff<RadialModel>();
  ExpectSameAsAutoDiff<OpenCVModel>();
  ExpectSameAsAutoDiff<OpenCVFisheyeModel>();
  ExpectSameAsAutoDiff<FullOpenCVModel>();
}

}  // namespace
}  // namespace densesfm::ba_internal
