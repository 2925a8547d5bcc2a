#include "densesfm/scene/rigid3.h"

#include <random>

#include <gtest/gtest.h>

namespace densesfm {
namespace {

Rigid3d RandomRigid(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  q.normalize();
  return Rigid3d(q, Eigen::Vector3d(n(rng), n(rng), n(rng)));
}

TEST(Rigid3d, InverseAndComposition) {
  std::mt19937 rng(3);
  const Rigid3d a = RandomRigid(rng), b = RandomRigid(rng);
  const Eigen::Vector3d x(0.3, -1.2, 2.0);
  EXPECT_LT(((a * b) * x - a * (b * x)).norm(), 1e-12);
  EXPECT_LT((a.Inverse() * (a * x) - x).norm(), 1e-12);
  const Rigid3d from_matrix = Rigid3d::FromMatrix(a.ToMatrix());
  EXPECT_LT((from_matrix * x - a * x).norm(), 1e-12);
}

TEST(Sim3d, EstimateRecoversTransformAndPoses) {
  std::mt19937 rng(5);
  Sim3d truth;
  truth.scale = 2.5;
  truth.rotation = RandomRigid(rng).rotation;
  truth.translation = Eigen::Vector3d(1, -2, 3);
  std::vector<Eigen::Vector3d> src, dst;
  std::normal_distribution<double> n(0.0, 1.0);
  for (int i = 0; i < 10; ++i) {
    src.emplace_back(n(rng), n(rng), n(rng));
    dst.push_back(truth * src.back());
  }
  Sim3d estimate;
  ASSERT_TRUE(EstimateSim3d(src, dst, &estimate));
  EXPECT_NEAR(estimate.scale, truth.scale, 1e-9);
  EXPECT_LT((estimate * src[0] - dst[0]).norm(), 1e-9);
  // A camera seeing a point keeps seeing it (up to scale) after the transform.
  const Rigid3d cam_from_src = RandomRigid(rng);
  const Rigid3d cam_from_dst = estimate.TransformPose(cam_from_src);
  const Eigen::Vector3d in_cam = cam_from_src * src[1];
  EXPECT_LT((cam_from_dst * dst[1] - truth.scale * in_cam).norm(), 1e-8);
  EXPECT_LT(((estimate.Inverse() * dst[2]) - src[2]).norm(), 1e-9);
}

TEST(Sim3d, DegenerateInputFails) {
  Sim3d estimate;
  EXPECT_FALSE(EstimateSim3d({Eigen::Vector3d::Zero()}, {Eigen::Vector3d::Zero()}, &estimate));
}

}  // namespace
}  // namespace densesfm
