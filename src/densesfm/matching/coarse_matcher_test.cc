// Pose-free coarse seeding: F from dense grid descriptors on pairs SIFT
// cannot seed, in-plane rotation, and rejection of unrelated views, checked
// against the exact correspondences of the synthetic test pairs.

#include "densesfm/matching/coarse_matcher.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "densesfm/matching/epipm.h"
#include "densesfm/matching/sampling.h"
#include "densesfm/matching/test_scenes.h"

namespace densesfm {
namespace {

// The pair with B turned upside down; GT maps A pixels to the turned B.
test::TestPair TurnB(test::TestPair pair) {
  cv::flip(pair.b, pair.b, -1);
  Eigen::Matrix3d turn;
  turn << -1, 0, pair.b.cols, 0, -1, pair.b.rows, 0, 0, 1;
  pair.h_left = turn * pair.h_left;
  pair.h_right = turn * pair.h_right;
  return pair;
}

double MedianEpipolarError(const TwoViewGeometry& g, const test::TestPair& pair) {
  std::vector<double> errors;
  for (int y = 20; y < pair.a.rows - 20; y += 10) {
    for (int x = 20; x < pair.a.cols - 20; x += 10) {
      const Eigen::Vector2d xa(x + 0.5, y + 0.5);
      const Eigen::Vector2d xb = pair.Gt(xa);
      if (xb.x() < 0 || xb.y() < 0 || xb.x() > pair.b.cols || xb.y() > pair.b.rows) continue;
      const Eigen::Vector3d la = g.F * xa.homogeneous();
      const double r = std::abs(xb.homogeneous().dot(la));
      errors.push_back(r / la.head<2>().norm());
    }
  }
  if (errors.empty()) return 1e9;
  std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
  return errors[errors.size() / 2];
}

TEST(CoarseMatcher, GridFeaturesSkipFlatCellsAndDescribeEveryRotation) {
  cv::Mat image = test::ProceduralTexture(cv::Size(320, 240), 5);
  image(cv::Rect(0, 0, 160, 240)).setTo(cv::Scalar(0, 0, 0));  // Flat left half.
  MatchingOptions options;
  const GridFeatures features = ExtractGridFeatures(image, options);
  ASSERT_EQ(features.descriptors.size(), static_cast<size_t>(options.coarse_rotations));
  ASSERT_GT(features.xy.size(), 400u);
  for (const auto& xy : features.xy) EXPECT_GT(xy.x(), 150.f);
  for (const cv::Mat& d : features.descriptors) {
    EXPECT_EQ(d.rows, static_cast<int>(features.xy.size()));
    EXPECT_NEAR(cv::norm(d.row(0)), 1.0, 1e-4);
  }
}

TEST(CoarseMatcher, UprightAndUpsideDownPairsGiveTheTrueF) {
  const MatchingOptions options;
  for (const bool turned : {false, true}) {
    const test::TestPair pair = turned ? TurnB(test::MakeCornerPair(cv::Size(320, 240), 3))
                                       : test::MakeCornerPair(cv::Size(320, 240), 3);
    const GridFeatures a = ExtractGridFeatures(pair.a, options);
    const GridFeatures b = ExtractGridFeatures(pair.b, options);
    const TwoViewGeometry g = EstimateCoarseGeometry(a, b, options);
    ASSERT_TRUE(g.ok()) << (turned ? "turned: " : "upright: ") << g.failure;
    EXPECT_GE(g.num_inliers, options.min_inliers);
    EXPECT_LT(MedianEpipolarError(g, pair), 3.0) << (turned ? "turned" : "upright");
  }
}

TEST(CoarseMatcher, UnrelatedTexturesFail) {
  const MatchingOptions options;
  const GridFeatures a =
      ExtractGridFeatures(test::ProceduralTexture(cv::Size(320, 240), 11), options);
  const GridFeatures b =
      ExtractGridFeatures(test::ProceduralTexture(cv::Size(320, 240), 12), options);
  EXPECT_FALSE(EstimateCoarseGeometry(a, b, options).ok());
}

// SIFT is made to fail (a ratio no match passes): the coarse seed carries the
// pair, and the final matches are as accurate as SIFT-seeded ones.
TEST(CoarseMatcher, SeedsEpiPMWhenSiftFails) {
  const test::TestPair pair = TurnB(test::MakeCornerPair(cv::Size(320, 240), 3));
  MatchingOptions options;
  options.coarse_seed = true;
  options.sift_ratio = 0.01;
  MatchingOptions no_seed = options;
  no_seed.coarse_seed = false;
  const MatchImage a{"a.png", pair.a, {}}, b{"b.png", pair.b, {}};
  EXPECT_FALSE(EpiPMMatcher(no_seed).Match(a, b).ok());
  EpiPMMatcher matcher(options);
  const DenseWarp warp = matcher.Match(a, b);
  ASSERT_TRUE(warp.ok()) << warp.failure;
  const auto matches =
      SampleMatches(warp, MakeSamplingOptions(options, warp, matcher.SampleThreshold()));
  ASSERT_GT(matches.size(), 1000u);
  size_t within1 = 0;
  for (const PointMatch& m : matches) {
    within1 += (pair.Gt(Eigen::Vector2d(m.xa, m.ya)) - Eigen::Vector2d(m.xb, m.yb)).norm() <= 1.0;
  }
  EXPECT_GE(static_cast<double>(within1) / matches.size(), 0.7);
}

}  // namespace
}  // namespace densesfm
