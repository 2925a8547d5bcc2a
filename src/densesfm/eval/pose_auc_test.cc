#include "densesfm/eval/pose_auc.h"

#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

Eigen::Quaterniond RotZDeg(double deg) {
  return Eigen::Quaterniond(Eigen::AngleAxisd(deg * M_PI / 180.0, Eigen::Vector3d::UnitZ()));
}

Reconstruction MakeModel(const std::vector<Rigid3d>& poses) {
  Reconstruction model;
  model.AddCamera(Camera::Create(1, CameraModelId::kSimplePinhole, 500.0, 640, 480));
  for (size_t i = 0; i < poses.size(); ++i) {
    Image image;
    image.image_id = static_cast<image_t>(i + 1);
    image.name = "img" + std::to_string(i + 1) + ".png";
    image.camera_id = 1;
    image.cam_from_world = poses[i];
    model.AddImage(image);
  }
  return model;
}

Reconstruction MakeRandomModel(size_t num_images, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  std::vector<Rigid3d> poses;
  for (size_t i = 0; i < num_images; ++i) {
    const Eigen::Quaterniond q(normal(rng), normal(rng), normal(rng), normal(rng));
    poses.emplace_back(q.normalized(), Eigen::Vector3d(normal(rng), normal(rng), normal(rng)));
  }
  return MakeModel(poses);
}

TEST(PoseAuc, WorkedVectorFromProtocol) {
  const std::vector<double> errors = {2.0, kInf, 0.5};  // Unsorted on purpose.
  EXPECT_NEAR(PoseAuc(errors, 1.0), 0.25, 1e-12);
  EXPECT_NEAR(PoseAuc(errors, 3.0), 0.50, 1e-12);
  EXPECT_NEAR(PoseAuc(errors, 5.0), 17.0 / 30.0, 1e-12);  // 0.5667
}

TEST(PoseAuc, EdgeCases) {
  EXPECT_EQ(PoseAuc({}, 5.0), 0.0);
  EXPECT_EQ(PoseAuc({0.0, 0.0}, 1.0), 1.0);
  EXPECT_EQ(PoseAuc({kInf, std::nan("")}, 1.0), 0.0);
  // An error equal to the threshold is not below it.
  EXPECT_NEAR(PoseAuc({1.0}, 1.0), 0.0, 1e-15);
  // Single error 1 at threshold 2: triangle 0..1 to recall 1, then flat.
  EXPECT_NEAR(PoseAuc({1.0}, 2.0), (0.5 + 1.0) / 2.0, 1e-15);
}

TEST(PoseAuc, GroundTruthAgainstItselfIs100) {
  const Reconstruction gt = MakeRandomModel(6, 1);
  const PoseEvaluation eval = EvaluatePoses(gt, gt);
  EXPECT_EQ(eval.num_gt_images, 6u);
  EXPECT_EQ(eval.num_registered, 6u);
  ASSERT_EQ(eval.pairs.size(), 15u);
  ASSERT_EQ(eval.auc_percent.size(), 5u);
  for (const double auc : eval.auc_percent) EXPECT_DOUBLE_EQ(auc, 100.0);
  EXPECT_LT(eval.median_error_deg, 1e-9);
}

TEST(PoseAuc, InvariantToSimilarityOfEstimate) {
  const Reconstruction gt = MakeRandomModel(7, 2);
  Sim3d sim;
  sim.scale = 3.7;
  sim.rotation = Eigen::Quaterniond(0.3, -0.5, 0.7, 0.2).normalized();
  sim.translation = Eigen::Vector3d(10.0, -4.0, 2.5);
  Reconstruction estimate = gt;
  for (const auto& [id, image] : gt.Images()) {
    estimate.GetImage(id).cam_from_world = sim.TransformPose(image.cam_from_world);
  }
  const PoseEvaluation eval = EvaluatePoses(gt, estimate);
  for (const PairPoseError& pair : eval.pairs) {
    EXPECT_LT(pair.rotation_error_deg, 1e-6);
    EXPECT_LT(pair.translation_error_deg, 1e-6);
  }
  for (const double auc : eval.auc_percent) EXPECT_NEAR(auc, 100.0, 1e-4);
}

TEST(PoseAuc, MissingImageCountsAsInfinite) {
  const Reconstruction gt = MakeRandomModel(5, 3);
  Reconstruction estimate = gt;
  estimate.DeleteImage(2);
  const PoseEvaluation eval = EvaluatePoses(gt, estimate);
  EXPECT_EQ(eval.num_registered, 4u);
  ASSERT_EQ(eval.pairs.size(), 10u);
  size_t unregistered = 0;
  for (const PairPoseError& pair : eval.pairs) {
    if (!pair.registered) {
      ++unregistered;
      EXPECT_TRUE(pair.gt_image_id1 == 2 || pair.gt_image_id2 == 2);
      EXPECT_EQ(pair.error_deg, kInf);
    }
  }
  EXPECT_EQ(unregistered, 4u);
  // 6 perfect pairs out of 10 at every threshold.
  for (const double auc : eval.auc_percent) EXPECT_NEAR(auc, 60.0, 1e-9);
}

TEST(PoseAuc, MatchesImagesByNameNotId) {
  const Reconstruction gt = MakeRandomModel(4, 4);
  Reconstruction estimate;
  estimate.AddCamera(gt.GetCamera(1));
  for (const auto& [id, image] : gt.Images()) {
    Image renumbered = image;
    renumbered.image_id = 100 - id;
    estimate.AddImage(renumbered);
  }
  const PoseEvaluation eval = EvaluatePoses(gt, estimate);
  EXPECT_EQ(eval.num_registered, 4u);
  for (const double auc : eval.auc_percent) EXPECT_DOUBLE_EQ(auc, 100.0);
}

TEST(PoseAuc, HandCheckedThreeImages) {
  // GT: three cameras with identity rotation, centres at 0, (1,0,0), (0,1,0).
  const Reconstruction gt =
      MakeModel({Rigid3d(), Rigid3d(Eigen::Quaterniond::Identity(), {-1, 0, 0}),
                 Rigid3d(Eigen::Quaterniond::Identity(), {0, -1, 0})});
  // Estimate: camera 3 turned by 2° about z, translation unchanged.
  const Reconstruction est =
      MakeModel({Rigid3d(), Rigid3d(Eigen::Quaterniond::Identity(), {-1, 0, 0}),
                 Rigid3d(RotZDeg(2.0), {0, -1, 0})});
  const PoseEvaluation eval = EvaluatePoses(gt, est);
  ASSERT_EQ(eval.pairs.size(), 3u);
  // (1,2) exact.
  EXPECT_NEAR(eval.pairs[0].error_deg, 0.0, 1e-12);
  // (1,3): ΔR = Rz(2°), Δt = (0,-1,0) in both.
  EXPECT_NEAR(eval.pairs[1].rotation_error_deg, 2.0, 1e-12);
  EXPECT_NEAR(eval.pairs[1].translation_error_deg, 0.0, 1e-12);
  // (2,3): Δt_est = (0,-1,0) - Rz(2°)(-1,0,0) = (cos2°, sin2° - 1, 0), Δt_gt = (1,-1,0).
  const double s = std::sin(2.0 * M_PI / 180.0), c = std::cos(2.0 * M_PI / 180.0);
  const double expected_t = 45.0 - std::atan2(1.0 - s, c) * 180.0 / M_PI;
  EXPECT_NEAR(eval.pairs[2].rotation_error_deg, 2.0, 1e-12);
  EXPECT_NEAR(eval.pairs[2].translation_error_deg, expected_t, 1e-10);
  EXPECT_NEAR(eval.pairs[2].error_deg, 2.0, 1e-12);
  // Errors {0, 2, 2}: recall 1/3 from 0, reaching 1 at 2°.
  const std::vector<double> expected = {100.0 / 3.0, 200.0 / 3.0, 80.0, 90.0, 95.0};
  for (size_t i = 0; i < expected.size(); ++i) {
    EXPECT_NEAR(eval.auc_percent[i], expected[i], 1e-9) << eval.thresholds_deg[i];
  }
  EXPECT_NEAR(eval.median_rotation_error_deg, 2.0, 1e-12);
  EXPECT_NEAR(eval.median_translation_error_deg, 0.0, 1e-12);
}

TEST(PoseAuc, TranslationSignIsKept) {
  const Reconstruction gt =
      MakeModel({Rigid3d(), Rigid3d(Eigen::Quaterniond::Identity(), {-1, 0, 0})});
  const Reconstruction est =
      MakeModel({Rigid3d(), Rigid3d(Eigen::Quaterniond::Identity(), {1, 0, 0})});
  const PoseEvaluation eval = EvaluatePoses(gt, est);
  ASSERT_EQ(eval.pairs.size(), 1u);
  EXPECT_NEAR(eval.pairs[0].translation_error_deg, 180.0, 1e-12);
}

TEST(PoseAuc, FewerThanTwoImagesGivesZeroAndBadOptionsThrow) {
  const Reconstruction gt = MakeRandomModel(1, 5);
  const PoseEvaluation eval = EvaluatePoses(gt, gt);
  EXPECT_TRUE(eval.pairs.empty());
  for (const double auc : eval.auc_percent) EXPECT_EQ(auc, 0.0);
  PoseAucOptions options;
  options.thresholds_deg = {1.0, -2.0};
  EXPECT_THROW(EvaluatePoses(gt, gt, options), Error);
}

}  // namespace
}  // namespace densesfm
