#include "densesfm/pipeline/pose_guided_matching.h"

#include <algorithm>
#include <cmath>
#include <map>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "densesfm/matching/match_images.h"
#include "densesfm/pipeline/posed_model_test_util.h"
#include "densesfm/synth/synthetic_scene.h"
#include "densesfm/testing/testing.h"

namespace densesfm {
namespace {

namespace fs = std::filesystem;

// A rendered orbit on disk with a model of all its views: GT poses and a
// 3 px grid of points cast from the first view.
struct PosedScene {
  SyntheticScene scene;
  fs::path image_dir;
  Reconstruction model;
  std::vector<std::string> names;
};

PosedScene MakePosedScene(int num_images, double arc_degrees, double texture_contrast,
                          const fs::path& dir) {
  SyntheticSceneOptions options;
  options.num_images = num_images;
  options.width = 320;
  options.height = 240;
  options.supersampling = 1;
  options.num_gt_points = 100;
  options.orbit_arc_degrees = arc_degrees;
  options.texture_contrast = texture_contrast;
  options.seed = 5;
  PosedScene s{GenerateSyntheticScene(options), dir / "images", {}, {}};
  s.scene.Write(dir);
  std::vector<image_t> ids;
  for (const auto& [id, image] : s.scene.model().Images()) {
    ids.push_back(id);
    s.names.push_back(image.name);
  }
  const cv::Mat first = cv::imread((s.image_dir / s.names.front()).string());
  s.model = testing::ModelWithCastPoints(s.scene, ids, ids.front(), 3, first);
  return s;
}

MatchingOptions EpiPMAt320() {
  MatchingOptions matching;
  matching.max_image_size = 320;
  matching.subpixel_max_image_size = 0;
  return matching;
}

// Median distance in B between each match and the GT projection of the
// surface point A's pixel sees.
double MedianMatchErrorPx(const PosedScene& s, const PairMatches& pair) {
  const Reconstruction& gt = s.scene.model();
  const Image& a = *gt.FindImageWithName(pair.name_a);
  const Image& b = *gt.FindImageWithName(pair.name_b);
  std::vector<double> errors;
  for (const PointMatch& m : pair.matches) {
    const auto xyz = s.scene.CastRay(a.image_id, Eigen::Vector2d(m.xa, m.ya));
    Eigen::Vector2d xb;
    if (!xyz || !gt.CameraOf(b).ProjectPoint(b.cam_from_world * *xyz, &xb)) continue;
    errors.push_back((xb - Eigen::Vector2d(m.xb, m.yb)).norm());
  }
  if (errors.empty()) return INFINITY;
  std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
  return errors[errors.size() / 2];
}

TEST(PoseGuidedMatching, SelectsOverlappingPairsWithoutMatchesAndTheirPoseGeometry) {
  // Four views 50 degrees of azimuth apart: rays of views two steps apart
  // meet at more than 60 degrees.
  const PosedScene s = MakePosedScene(4, 150.0, 1.0, testing::MakeScratchDir() / "scene");
  const std::vector<PoseGuidedPair> pairs =
      SelectPoseGuidedPairs({}, s.model, {{s.names[1], s.names[0]}});
  std::vector<std::pair<std::string, std::string>> selected;
  for (const PoseGuidedPair& pair : pairs) selected.emplace_back(pair.name_a, pair.name_b);
  const std::vector<std::pair<std::string, std::string>> expected = {{s.names[1], s.names[2]},
                                                                     {s.names[2], s.names[3]}};
  EXPECT_EQ(selected, expected);
  for (const PoseGuidedPair& pair : pairs) {
    ASSERT_GE(pair.geometry.points_a.size(), 50u);
    EXPECT_GE(pair.shared_fraction, 0.2);
    // The seeds are projections of the same points: on their epipolar lines.
    const Eigen::Matrix3d& F = pair.geometry.F;
    for (size_t k = 0; k < pair.geometry.points_a.size(); ++k) {
      const Eigen::Vector3d xa = pair.geometry.points_a[k].homogeneous();
      const Eigen::Vector3d xb = pair.geometry.points_b[k].homogeneous();
      const Eigen::Vector3d line = F * xa;
      ASSERT_LT(std::abs(xb.dot(line)) / line.head<2>().norm(), 1e-6);
    }
  }
  PoseGuidedMatchingOptions wide;
  wide.max_ray_angle_deg = 120;
  EXPECT_GT(SelectPoseGuidedPairs(wide, s.model, {}).size(), pairs.size() + 1);
  // One partner per image: image 1 has its matched pair already.
  PoseGuidedMatchingOptions one_partner;
  one_partner.max_partners_per_image = 1;
  const std::vector<PoseGuidedPair> limited =
      SelectPoseGuidedPairs(one_partner, s.model, {{s.names[1], s.names[0]}});
  ASSERT_EQ(limited.size(), 1u);
  EXPECT_EQ(limited[0].name_a, s.names[2]);
  EXPECT_EQ(limited[0].name_b, s.names[3]);
  wide.max_partners_per_image = 1;
  std::map<std::string, int> partners;
  for (const PoseGuidedPair& pair : SelectPoseGuidedPairs(wide, s.model, {})) {
    EXPECT_EQ(++partners[pair.name_a], 1) << pair.name_a;
    EXPECT_EQ(++partners[pair.name_b], 1) << pair.name_b;
  }
  EXPECT_FALSE(partners.empty());
}

TEST(PoseGuidedMatching, KnownGeometryMatchesAPairSiftCannotSeed) {
  const PosedScene s = MakePosedScene(2, 40.0, 1.0, testing::MakeScratchDir() / "scene");
  const std::vector<ImagePair> pair = {{s.names[0], s.names[1]}};
  // An inlier gate no SIFT F passes stands in for a pair too weak to seed.
  MatchingOptions matching = EpiPMAt320();
  matching.min_inliers = 100000;
  const MatchStore sift_store(s.image_dir.parent_path() / "sift");
  MatchImages(s.image_dir, s.names, pair, matching, sift_store);
  const PairMatches failed = sift_store.Read(s.names[0], s.names[1]);
  ASSERT_FALSE(failed.ok());
  EXPECT_EQ(failed.failure.rfind("pair failed: only ", 0), 0u) << failed.failure;

  const std::vector<PoseGuidedPair> selected = SelectPoseGuidedPairs({}, s.model, {});
  ASSERT_EQ(selected.size(), 1u);
  auto known = std::make_shared<KnownPairGeometries>();
  (*known)[pair[0]] = selected[0].geometry;
  const MatchStore store(s.image_dir.parent_path() / "pose-guided");
  MatchImages(s.image_dir, s.names, pair, matching, store, known);
  const PairMatches matches = store.Read(s.names[0], s.names[1]);
  ASSERT_TRUE(matches.ok()) << matches.failure;
  EXPECT_GT(matches.matches.size(), 1000u);
  EXPECT_LT(MedianMatchErrorPx(s, matches), 0.5);
}

TEST(PoseGuidedMatching, AddsPairsToTheModelAndKeepsPointsOfImagesNoPairReaches) {
  // Views 25 degrees apart; two of the consecutive pairs were matched.
  PosedScene s = MakePosedScene(4, 75.0, 1.0, testing::MakeScratchDir() / "scene");
  const fs::path dir = s.image_dir.parent_path();
  const MatchStore store(dir / "matches");
  const std::vector<ImagePair> consecutive = {{s.names[0], s.names[1]}, {s.names[1], s.names[2]}};
  MatchImages(s.image_dir, s.names, consecutive, EpiPMAt320(), store);
  const std::vector<PairMatches> matches = ReadStoredMatches(store);
  ASSERT_EQ(matches.size(), 2u);

  InitialSfmOptions sfm;
  sfm.extract_colors = false;
  sfm.matching_max_image_size = 320;
  // Retriangulated alone, the last view (in no pair) keeps the points it had.
  InitialSfmResult alone;
  alone.model = s.model;
  const size_t last_points = s.model.FindImageWithName(s.names[3])->NumPoints3D();
  ASSERT_GT(last_points, 100u);
  RetriangulateInitialModel(sfm, s.image_dir, matches, &alone);
  EXPECT_EQ(alone.model.Images().size(), 4u);
  EXPECT_EQ(alone.model.FindImageWithName(s.names[3])->NumPoints3D(), last_points);
  EXPECT_NO_THROW(alone.model.Validate("retriangulated"));

  // Pose-guided matching adds the overlapping pairs, among them the last
  // view's, which is then triangulated from its new matches.
  InitialSfmResult guided;
  guided.model = s.model;
  const PoseGuidedSummary summary =
      MatchPoseGuidedPairs({}, EpiPMAt320(), sfm, s.image_dir, matches, dir / "work", &guided);
  EXPECT_GE(summary.num_candidates, 3u) << summary.Report();
  EXPECT_EQ(summary.num_matched, summary.num_candidates) << summary.Report();
  EXPECT_GT(summary.num_matches, 1000u);
  EXPECT_NO_THROW(guided.model.Validate("pose-guided"));
  EXPECT_GT(guided.model.FindImageWithName(s.names[3])->NumPoints3D(), 1000u);
  EXPECT_LT(guided.model.ComputeMeanReprojectionError(), 1.0);
  EXPECT_EQ(guided.summary.num_pairs, summary.num_matched);

  // Nothing to do once every overlapping pair has matches.
  std::vector<PairMatches> all = matches;
  for (PairMatches& pair : ReadStoredMatches(MatchStore(dir / "work" / "pose-guided-matches"))) {
    all.push_back(std::move(pair));
  }
  EXPECT_EQ(MatchPoseGuidedPairs({}, EpiPMAt320(), sfm, s.image_dir, all, dir / "work2", &guided)
                .num_candidates,
            0u);
}

}  // namespace
}  // namespace densesfm
