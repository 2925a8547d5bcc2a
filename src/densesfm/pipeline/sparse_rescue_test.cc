#include "densesfm/pipeline/sparse_rescue.h"

#include <cmath>
#include <cstdio>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "densesfm/eval/pose_auc.h"
#include "densesfm/pipeline/photometric_check.h"
#include "densesfm/pipeline/posed_model_test_util.h"
#include "densesfm/synth/synthetic_scene.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

namespace fs = std::filesystem;

// A rendered orbit written to disk, and a model of every view but the last
// with GT poses and dense points: a 3 px grid of surface points cast from the
// first view, observed in each registered view that sees them.
struct RescueScene {
  SyntheticScene scene;
  fs::path image_dir;
  Reconstruction model;
  std::vector<ListedImage> listed;
  image_t missing_id = kInvalidImageId;
};

RescueScene MakeRescueScene(uint64_t seed, const fs::path& dir) {
  SyntheticSceneOptions options;
  options.num_images = 4;
  options.width = 320;
  options.height = 240;
  options.supersampling = 1;
  options.num_gt_points = 100;
  options.orbit_arc_degrees = 45.0;
  options.seed = seed;
  RescueScene r{GenerateSyntheticScene(options), {}, {}, {}, {}};
  r.scene.Write(dir);
  r.image_dir = dir / "images";
  const Reconstruction& gt = r.scene.model();
  std::vector<image_t> ids;
  for (const auto& [id, image] : gt.Images()) {
    ids.push_back(id);
    r.listed.push_back({image.name, "", gt.CameraOf(image).width, gt.CameraOf(image).height});
  }
  r.missing_id = ids.back();
  ids.pop_back();
  // Point colours from the first view, as the initial SfM extracts them.
  const cv::Mat first_pixels = cv::imread((r.image_dir / gt.GetImage(ids.front()).name).string());
  r.model = testing::ModelWithCastPoints(r.scene, ids, ids.front(), 3, first_pixels);
  return r;
}

// Degrees between the rescued view's rotation and its ground truth.
double RescuedRotationErrorDeg(const RescueScene& r, const Image& rescued) {
  return RotationErrorDeg(rescued.cam_from_world.rotation,
                          r.scene.model().GetImage(r.missing_id).cam_from_world.rotation);
}

MatchingOptions MatchingAt320() {
  MatchingOptions matching;
  matching.max_image_size = 320;
  return matching;
}

TEST(SparseRescue, RegistersAnImageWithoutVerifiedPairsFromLiftedSiftMatches) {
  RescueScene r = MakeRescueScene(11, testing::MakeScratchDir() / "scene");
  const size_t points_before = r.model.Points3D().size();
  const SparseRescueSummary summary =
      RescueUnregisteredImages({}, MatchingAt320(), r.image_dir, r.listed, &r.model);
  ASSERT_EQ(summary.num_candidates, 1u);
  ASSERT_EQ(summary.registered.size(), 1u) << summary.Report();
  EXPECT_TRUE(summary.failed.empty());
  const Image* rescued = r.model.FindImageWithName(r.listed.back().name);
  ASSERT_NE(rescued, nullptr);
  const Image& truth = r.scene.model().GetImage(r.missing_id);
  EXPECT_LT(RescuedRotationErrorDeg(r, *rescued), 0.2);
  const Eigen::Vector3d centre = rescued->cam_from_world.Inverse().translation;
  const Eigen::Vector3d true_centre = truth.cam_from_world.Inverse().translation;
  EXPECT_LT((centre - true_centre).norm(), 0.01 * true_centre.norm());
  // Every PnP inlier became a point seen by the new image and a partner.
  EXPECT_GE(summary.num_points_added, 30u);
  EXPECT_EQ(r.model.Points3D().size(), points_before + summary.num_points_added);
  EXPECT_EQ(rescued->NumPoints3D(), summary.num_points_added);
  EXPECT_LT(r.model.ComputeMeanReprojectionError(), 1.0);
  EXPECT_NO_THROW(r.model.Validate("rescued model"));
  // Nothing left to rescue.
  EXPECT_EQ(
      RescueUnregisteredImages({}, MatchingAt320(), r.image_dir, r.listed, &r.model).num_candidates,
      0u);
}

TEST(SparseRescue, LeavesTheModelAloneWhenTheImageShowsSomethingElse) {
  RescueScene r = MakeRescueScene(11, testing::MakeScratchDir() / "scene");
  // Another scene's view under the missing image's name.
  const RescueScene other =
      MakeRescueScene(12345, r.image_dir.parent_path().parent_path() / "other");
  const cv::Mat foreign = cv::imread((other.image_dir / other.listed.back().name).string());
  ASSERT_FALSE(foreign.empty());
  ASSERT_TRUE(cv::imwrite((r.image_dir / r.listed.back().name).string(), foreign));
  const size_t points_before = r.model.Points3D().size();
  const SparseRescueSummary summary =
      RescueUnregisteredImages({}, MatchingAt320(), r.image_dir, r.listed, &r.model);
  EXPECT_TRUE(summary.registered.empty());
  ASSERT_EQ(summary.failed.size(), 1u);
  EXPECT_NE(summary.failed[0].find(r.listed.back().name + ": "), std::string::npos);
  EXPECT_EQ(r.model.Images().size(), 3u);
  EXPECT_EQ(r.model.Points3D().size(), points_before);
}

// Only the photometric check can accept a pose with these options.
SparseRescueOptions PhotometricOnly() {
  SparseRescueOptions options;
  options.min_num_inliers = 1000000;
  return options;
}

TEST(SparseRescue, AcceptsFewerInliersWhenTheModelLooksLikeTheImage) {
  RescueScene r = MakeRescueScene(11, testing::MakeScratchDir() / "scene");
  const SparseRescueSummary summary =
      RescueUnregisteredImages(PhotometricOnly(), MatchingAt320(), r.image_dir, r.listed, &r.model);
  ASSERT_EQ(summary.registered.size(), 1u) << summary.Report();
  EXPECT_NE(summary.registered[0].find("photometric correlation"), std::string::npos);
  const Image* rescued = r.model.FindImageWithName(r.listed.back().name);
  ASSERT_NE(rescued, nullptr);
  EXPECT_LT(RescuedRotationErrorDeg(r, *rescued), 0.2);
}

TEST(SparseRescue, RejectsFewerInliersWhenThePointsDoNotLookLikeTheImage) {
  RescueScene r = MakeRescueScene(11, testing::MakeScratchDir() / "scene");
  // The same geometry with colours unrelated to the pixels.
  uint32_t state = 12345;
  for (const auto& [id, point] : r.model.Points3D()) {
    state = state * 1664525u + 1013904223u;
    const auto grey = static_cast<uint8_t>(state >> 24);
    r.model.GetPoint3D(id).color = Vector3ub(grey, grey, grey);
  }
  const SparseRescueSummary summary =
      RescueUnregisteredImages(PhotometricOnly(), MatchingAt320(), r.image_dir, r.listed, &r.model);
  EXPECT_TRUE(summary.registered.empty());
  ASSERT_EQ(summary.failed.size(), 1u);
  EXPECT_NE(
      summary.failed[0].find("photometric correlation >= 0.25 and contrast >= 0.05: they are"),
      std::string::npos)
      << summary.failed[0];
  EXPECT_EQ(r.model.Images().size(), 3u);
}

// The check the rescue and re-registration apply: the missing view's true
// pose passes, the same pose turned by 30 degrees does not.
TEST(PhotometricCheck, TheTruePosePassesATurnedOneDoesNot) {
  const RescueScene r = MakeRescueScene(11, testing::MakeScratchDir() / "scene");
  const Image& truth = r.scene.model().GetImage(r.missing_id);
  const Camera& camera = r.scene.model().CameraOf(truth);
  const cv::Mat pixels = cv::imread((r.image_dir / truth.name).string());
  const PhotometricScore right =
      ScorePosePhotometrically(r.model, camera, truth.cam_from_world, pixels, 1.0);
  Rigid3d turned = truth.cam_from_world;
  turned.rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(30.0 * M_PI / 180.0, Eigen::Vector3d::UnitY())) *
      turned.rotation;
  const PhotometricScore wrong = ScorePosePhotometrically(r.model, camera, turned, pixels, 1.0);
  std::printf("photometric check: true pose %.3f / %.3f, turned %.3f / %.3f\n", right.correlation,
              right.contrast, wrong.correlation, wrong.contrast);
  const ReregistrationOptions defaults;
  EXPECT_TRUE(
      right.Passes(defaults.min_photometric_correlation, defaults.min_photometric_contrast));
  EXPECT_FALSE(
      wrong.Passes(defaults.min_photometric_correlation, defaults.min_photometric_contrast));
  // Too few points in view: no score, and no pass.
  const PhotometricScore none =
      ScorePosePhotometrically(Reconstruction(), camera, truth.cam_from_world, pixels, 1.0);
  EXPECT_FALSE(none.Passes(-1.0, -2.0));
}

TEST(SparseRescue, UnreadableImageFailsWithItsName) {
  RescueScene r = MakeRescueScene(11, testing::MakeScratchDir() / "scene");
  fs::remove(r.image_dir / r.listed.back().name);
  const SparseRescueSummary summary =
      RescueUnregisteredImages({}, MatchingAt320(), r.image_dir, r.listed, &r.model);
  ASSERT_EQ(summary.failed.size(), 1u);
  EXPECT_EQ(summary.failed[0], r.listed.back().name + ": cannot read the image");
  SparseRescueOptions bad;
  bad.min_num_inliers = 2;
  EXPECT_THROW(RescueUnregisteredImages(bad, MatchingAt320(), r.image_dir, r.listed, &r.model),
               Error);
}

}  // namespace
}  // namespace densesfm
