#include "densesfm/eval/match_precision.h"

#include <gtest/gtest.h>

#include <cmath>

namespace densesfm {
namespace {

// Two cameras 1 m apart along x looking down +z, 30 degrees turned about y
// for the second; matches of points on z = 6, some moved along the epipolar
// line (still correct) and some across it.
struct TwoViews {
  Reconstruction gt;
  PairMatches pair;
};

TwoViews MakeTwoViews() {
  TwoViews v;
  v.gt.AddCamera(Camera::Create(1, CameraModelId::kSimplePinhole, 500.0, 640, 480));
  Image a;
  a.image_id = 1;
  a.name = "a.png";
  a.camera_id = 1;
  v.gt.AddImage(a);
  Image b = a;
  b.image_id = 2;
  b.name = "b.png";
  const Rigid3d world_from_b(
      Eigen::Quaterniond(Eigen::AngleAxisd(-30.0 * M_PI / 180.0, Eigen::Vector3d::UnitY())),
      Eigen::Vector3d(1.0, 0.0, 0.0));
  b.cam_from_world = world_from_b.Inverse();
  v.gt.AddImage(b);
  v.pair.name_a = "a.png";
  v.pair.name_b = "b.png";
  const Camera& camera = v.gt.GetCamera(1);
  for (int k = 0; k < 100; ++k) {
    const Eigen::Vector3d xyz(-0.5 + 0.01 * k, -0.3 + 0.006 * k, 6.0);
    const Eigen::Vector2d xa =
        camera.ImgFromCam((v.gt.GetImage(1).cam_from_world * xyz).hnormalized());
    const Eigen::Vector2d xb =
        camera.ImgFromCam((v.gt.GetImage(2).cam_from_world * xyz).hnormalized());
    // Every fourth match is 5 px off in y of image B: off the (mostly
    // horizontal) epipolar line.
    const double off = k % 4 == 0 ? 5.0 : 0.0;
    v.pair.matches.push_back({static_cast<float>(xa.x()), static_cast<float>(xa.y()),
                              static_cast<float>(xb.x()), static_cast<float>(xb.y() + off), 1.0f});
  }
  return v;
}

TEST(MatchPrecision, SharesWithinTheSampsonBoundOfTheTrueGeometry) {
  const TwoViews v = MakeTwoViews();
  PairMatches failed;
  failed.name_a = "a.png";
  failed.name_b = "b.png";
  failed.failure = "only 5 F inliers";
  PairMatches unknown = v.pair;
  unknown.name_b = "elsewhere.png";
  const std::vector<PairMatches> store = {v.pair, failed, unknown};
  const MatchPrecisionSummary summary = EvaluateMatchPrecision(v.gt, store, 2.0);
  ASSERT_EQ(summary.pairs.size(), 1u);
  EXPECT_EQ(summary.num_failed, 1u);
  EXPECT_EQ(summary.num_without_gt, 1u);
  const PairMatchPrecision& pair = summary.pairs[0];
  EXPECT_EQ(pair.num_matches, 100u);
  EXPECT_EQ(pair.num_correct, 75u);
  EXPECT_DOUBLE_EQ(pair.precision, 0.75);
  EXPECT_LT(pair.median_sampson_px, 1e-4);  // Float coordinates.
  EXPECT_NEAR(pair.view_angle_deg, 30.0, 1e-9);
  EXPECT_EQ(summary.NumPairsBelow(0.95), 1u);
  EXPECT_EQ(summary.NumPairsBelow(0.5), 0u);
  // A looser bound takes the 5 px matches in (their Sampson distance is below 5 px).
  EXPECT_EQ(EvaluateMatchPrecision(v.gt, store, 10.0).pairs[0].num_correct, 100u);
}

}  // namespace
}  // namespace densesfm
