#include "densesfm/pipeline/model_merging.h"

#include <algorithm>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "densesfm/eval/pose_auc.h"
#include "densesfm/pipeline/posed_model_test_util.h"
#include "densesfm/synth/synthetic_scene.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

namespace fs = std::filesystem;

// The frame a second model is expressed in: scale 0.4, a 70° turn and a shift.
Sim3d OtherFromWorld() {
  Sim3d t;
  t.scale = 0.4;
  t.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(1.2, Eigen::Vector3d(0.3, -0.5, 0.8).normalized()));
  t.translation = Eigen::Vector3d(2.0, -1.0, 0.5);
  return t;
}

// `model` moved into the frame other_from_world.
Reconstruction InFrame(const Reconstruction& model, const Sim3d& other_from_world) {
  Reconstruction moved = model;
  for (const auto& [id, image] : model.Images()) {
    moved.GetImage(id).cam_from_world = other_from_world.TransformPose(image.cam_from_world);
  }
  for (const auto& [id, point] : model.Points3D()) {
    moved.GetPoint3D(id).xyz = other_from_world * point.xyz;
  }
  return moved;
}

// An orbit split into two models: views 1-3 in the world frame and views
// 4-6 (points cast from view 4) in OtherFromWorld().
struct SplitScene {
  SyntheticScene scene;
  fs::path image_dir;
  Reconstruction main, other;
};

SplitScene MakeSplitScene(uint64_t seed, const fs::path& dir) {
  SyntheticSceneOptions options;
  options.num_images = 6;
  options.width = 320;
  options.height = 240;
  options.supersampling = 1;
  options.num_gt_points = 100;
  options.orbit_arc_degrees = 60.0;
  options.seed = seed;
  SplitScene s{GenerateSyntheticScene(options), dir / "images", {}, {}};
  s.scene.Write(dir);
  std::vector<image_t> ids;
  for (const auto& [id, image] : s.scene.model().Images()) ids.push_back(id);
  const std::vector<image_t> first(ids.begin(), ids.begin() + 3), second(ids.begin() + 3, ids.end());
  auto pixels = [&](image_t id) {
    return cv::imread((s.image_dir / s.scene.model().GetImage(id).name).string());
  };
  s.main = testing::ModelWithCastPoints(s.scene, first, first.front(), 3, pixels(first.front()));
  s.other = InFrame(
      testing::ModelWithCastPoints(s.scene, second, second.front(), 3, pixels(second.front())),
      OtherFromWorld());
  return s;
}

MatchingOptions SiftAt320() {
  MatchingOptions matching;
  matching.max_image_size = 320;
  return matching;
}

TEST(ModelMerging, FindsTheSimilarityAmongPooledCorrespondencesWithOutliers) {
  SplitScene s = MakeSplitScene(3, testing::MakeScratchDir() / "scene");
  // Correct correspondences on pairs (1, 4) and (2, 5): a surface point
  // in both frames at its projections; two thirds of all are random.
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const Sim3d other_from_world = OtherFromWorld();
  std::vector<MergeCorrespondence> correspondences;
  std::vector<bool> correct;
  const std::vector<std::pair<image_t, image_t>> pairs = {{1, 4}, {2, 5}, {3, 6}};
  for (const auto& [a, b] : pairs) {
    const Image& ia = s.main.GetImage(a);
    const Image& ib = s.other.GetImage(b);
    for (const auto& [id, point] : s.main.Points3D()) {
      Eigen::Vector2d xa, xb;
      const Eigen::Vector3d in_other = other_from_world * point.xyz;
      if (!s.main.CameraOf(ia).ProjectPoint(ia.cam_from_world * point.xyz, &xa) ||
          !s.other.CameraOf(ib).ProjectPoint(ib.cam_from_world * in_other, &xb) ||
          xb.x() < 0 || xb.y() < 0 || xb.x() > 320 || xb.y() > 240 || unit(rng) > 0.05) {
        continue;
      }
      correspondences.push_back({a, b, xa, xb, point.xyz, in_other});
      correct.push_back(true);
      for (int k = 0; k < 2; ++k) {
        MergeCorrespondence wrong = correspondences.back();
        wrong.other_xy = Eigen::Vector2d(320 * unit(rng), 240 * unit(rng));
        wrong.other_xyz = ib.cam_from_world.Inverse() *
                          ((0.5 + unit(rng)) * s.other.CameraOf(ib).CamFromImg(wrong.other_xy)
                                                   .homogeneous()
                                                   .eval());
        correspondences.push_back(wrong);
        correct.push_back(false);
      }
    }
  }
  const size_t num_correct = std::count(correct.begin(), correct.end(), true);
  ASSERT_GE(num_correct, 40u);
  const MergeTransform t = EstimateMergeTransform({}, s.main, s.other, correspondences, 1.0);
  ASSERT_TRUE(t.ok()) << t.failure;
  EXPECT_EQ(t.num_supporting_pairs, 3);
  size_t correct_inliers = 0;
  for (const size_t k : t.inliers) correct_inliers += correct[k] ? 1 : 0;
  EXPECT_EQ(correct_inliers, num_correct);
  EXPECT_LE(t.inliers.size(), num_correct + num_correct / 20);
  const Sim3d world_from_other = other_from_world.Inverse();
  EXPECT_NEAR(t.main_from_other.scale, world_from_other.scale, 1e-6);
  EXPECT_LT(RotationErrorDeg(t.main_from_other.rotation, world_from_other.rotation), 1e-4);
  EXPECT_LT((t.main_from_other.translation - world_from_other.translation).norm(), 1e-5);

  // Only the wrong ones: no transform.
  std::vector<MergeCorrespondence> wrong_only;
  for (size_t k = 0; k < correspondences.size(); ++k) {
    if (!correct[k]) wrong_only.push_back(correspondences[k]);
  }
  EXPECT_FALSE(EstimateMergeTransform({}, s.main, s.other, wrong_only, 1.0).ok());
}

TEST(ModelMerging, JoinsTwoModelsOfOneOrbitThroughLiftedSiftMatches) {
  SplitScene s = MakeSplitScene(3, testing::MakeScratchDir() / "scene");
  const size_t points = s.main.Points3D().size() + s.other.Points3D().size();
  {
    ModelMergingOptions o;
    for (double px : {8.0, 4.0, 2.0, 1.0, 0.5}) {
      o.max_error_px = px;
      o.min_inliers = 3;
      // GT transform support
      std::cerr << "px " << px << "\n";
      (void)o;
    }
  }
  std::vector<PairMatches> links;
  const ModelMergingSummary summary =
      MergeModels({}, SiftAt320(), s.image_dir, {s.other}, &s.main, &links);
  ASSERT_EQ(summary.merged.size(), 1u) << summary.Report();
  // The supporting matches link images of the two models, on the GT geometry.
  size_t num_links = 0;
  for (const PairMatches& pair : links) {
    const Image& a = *s.scene.model().FindImageWithName(pair.name_a);
    const Image& b = *s.scene.model().FindImageWithName(pair.name_b);
    EXPECT_LE(a.image_id, 3u);
    EXPECT_GE(b.image_id, 4u);
    const Eigen::Matrix3d F = FundamentalMatrix(s.scene.model().CameraOf(a), a,
                                                s.scene.model().CameraOf(b), b);
    for (const PointMatch& m : pair.matches) {
      const Eigen::Vector3d line = F * Eigen::Vector3d(m.xa, m.ya, 1.0);
      const double distance =
          std::abs(line.dot(Eigen::Vector3d(m.xb, m.yb, 1.0))) / line.head<2>().norm();
      EXPECT_LT(distance, 4.0);
      ++num_links;
    }
  }
  EXPECT_GE(num_links, 100u);
  EXPECT_EQ(summary.num_images_added, 3u);
  ASSERT_EQ(s.main.Images().size(), 6u);
  EXPECT_EQ(s.main.Points3D().size(), points);
  EXPECT_NO_THROW(s.main.Validate("merged model"));
  for (const auto& [id, truth] : s.scene.model().Images()) {
    const Image& merged = s.main.GetImage(id);
    EXPECT_LT(RotationErrorDeg(merged.cam_from_world.rotation, truth.cam_from_world.rotation), 0.1)
        << truth.name;
    EXPECT_LT((merged.ProjectionCenter() - truth.ProjectionCenter()).norm(),
              0.005 * truth.ProjectionCenter().norm())
        << truth.name;
  }
  EXPECT_LT(s.main.ComputeMeanReprojectionError(), 0.1);
}

TEST(ModelMerging, LeavesAModelOfAnotherSceneOut) {
  const fs::path dir = testing::MakeScratchDir();
  SplitScene s = MakeSplitScene(3, dir / "scene");
  // The second model's images replaced by another scene's views.
  const SplitScene t = MakeSplitScene(8, dir / "other");
  const std::vector<std::string> names = {"view_000.png", "view_001.png", "view_002.png"};
  for (const auto& [id, image] : s.other.Images()) {
    const std::string& source = names[static_cast<size_t>(id - 4)];
    fs::copy_file(t.image_dir / source, s.image_dir / image.name,
                  fs::copy_options::overwrite_existing);
  }
  const ModelMergingSummary summary =
      MergeModels({}, SiftAt320(), s.image_dir, {s.other}, &s.main);
  EXPECT_TRUE(summary.merged.empty()) << summary.Report();
  ASSERT_EQ(summary.failed.size(), 1u);
  EXPECT_EQ(s.main.Images().size(), 3u);
}

TEST(ModelMerging, OptionsRejectImpossibleValues) {
  ModelMergingOptions options;
  options.min_inliers = 2;
  EXPECT_THROW(options.Check(), Error);
}

}  // namespace
}  // namespace densesfm
