#include "densesfm/matching/epipm.h"

#include <chrono>
#include <cmath>

#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include "densesfm/matching/sampling.h"
#include "densesfm/matching/test_scenes.h"

namespace densesfm {
namespace {

struct Accuracy {
  size_t count = 0;
  double within1 = 0, within3 = 0;
};

Accuracy Evaluate(const std::vector<PointMatch>& matches, const test::TestPair& pair) {
  Accuracy acc;
  acc.count = matches.size();
  for (const PointMatch& m : matches) {
    const double err = (pair.Gt(Eigen::Vector2d(m.xa, m.ya)) - Eigen::Vector2d(m.xb, m.yb)).norm();
    acc.within1 += err <= 1.0;
    acc.within3 += err <= 3.0;
  }
  if (acc.count > 0) {
    acc.within1 /= acc.count;
    acc.within3 /= acc.count;
  }
  return acc;
}

Accuracy RunPair(const test::TestPair& pair, DenseWarp* warp_out = nullptr) {
  MatchingOptions options;
  EpiPMMatcher matcher(options);
  MatchImage a{"a.png", pair.a, {}}, b{"b.png", pair.b, {}};
  const auto start = std::chrono::steady_clock::now();
  DenseWarp warp = matcher.Match(a, b);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_TRUE(warp.ok()) << warp.failure;
  const auto matches =
      SampleMatches(warp, MakeSamplingOptions(options, warp, matcher.SampleThreshold()));
  const Accuracy acc = Evaluate(matches, pair);
  spdlog::info("EpiPM test pair: {} matches, {:.1f}% within 1 px, {:.1f}% within 3 px, {:.2f} s",
               acc.count, 100 * acc.within1, 100 * acc.within3, seconds);
  if (warp_out) *warp_out = warp;
  return acc;
}

TEST(EpiPM, TwoPlaneCornerMatchesGroundTruth) {
  const auto pair = test::MakeCornerPair(cv::Size(320, 240), 3);
  DenseWarp warp;
  const Accuracy acc = RunPair(pair, &warp);
  EXPECT_EQ(warp.grid_a, cv::Size(160, 120));
  EXPECT_GT(acc.count, 1500u);
  EXPECT_GE(acc.within3, 0.9);
  EXPECT_GE(acc.within1, 0.7);
}

TEST(EpiPM, PlanarPairUsesHomographyModeAndMatchesGroundTruth) {
  const auto pair = test::MakeHomographyPair(cv::Size(320, 240), 5);
  const Accuracy acc = RunPair(pair);
  EXPECT_GT(acc.count, 1500u);
  EXPECT_GE(acc.within3, 0.95);
  EXPECT_GE(acc.within1, 0.8);
}

TEST(EpiPM, WarpIsInOriginalPixelsWhenImagesAreDownscaled) {
  // The matcher sees 320x240 but reports positions in 640x480 originals.
  const auto pair = test::MakeHomographyPair(cv::Size(320, 240), 9);
  MatchingOptions options;
  EpiPMMatcher matcher(options);
  MatchImage a{"a", pair.a, cv::Size(640, 480)}, b{"b", pair.b, cv::Size(640, 480)};
  const DenseWarp warp = matcher.Match(a, b);
  ASSERT_TRUE(warp.ok()) << warp.failure;
  const auto matches =
      SampleMatches(warp, MakeSamplingOptions(options, warp, matcher.SampleThreshold()));
  ASSERT_GT(matches.size(), 500u);
  size_t good = 0;
  for (const PointMatch& m : matches) {
    const Eigen::Vector2d gt = 2.0 * pair.Gt(Eigen::Vector2d(m.xa / 2, m.ya / 2));
    good += (gt - Eigen::Vector2d(m.xb, m.yb)).norm() <= 6.0;
  }
  EXPECT_GE(static_cast<double>(good) / matches.size(), 0.95);
}

TEST(EpiPM, SimdCostKernelAgreesWithScalar) {
  // The AVX2 kernel only changes float rounding, so PatchMatch may take a
  // different path in some cells but must land on the same warp.
  const auto pair = test::MakeCornerPair(cv::Size(320, 240), 3);
  DenseWarp warp[2];
  for (int simd = 0; simd < 2; ++simd) {
    EpiPMMatcher matcher(MatchingOptions{});
    matcher.set_simd(simd == 1);
    warp[simd] = matcher.Match({"a", pair.a, {}}, {"b", pair.b, {}});
    ASSERT_TRUE(warp[simd].ok()) << warp[simd].failure;
  }
  size_t both = 0, agree = 0, certain[2] = {0, 0};
  for (int j = 0; j < warp[0].grid_a.height; ++j) {
    for (int i = 0; i < warp[0].grid_a.width; ++i) {
      bool c[2];
      for (int k = 0; k < 2; ++k) {
        c[k] = warp[k].cert_ab.at<float>(j, i) >= 0.5f;
        certain[k] += c[k];
      }
      if (!c[0] || !c[1]) continue;
      ++both;
      const cv::Vec2f d = warp[0].warp_ab.at<cv::Vec2f>(j, i) - warp[1].warp_ab.at<cv::Vec2f>(j, i);
      agree += std::hypot(d[0], d[1]) <= 0.5;
    }
  }
  ASSERT_GT(certain[0], 10000u);
  EXPECT_NEAR(static_cast<double>(certain[1]) / certain[0], 1.0, 0.01);
  // Measured: the same 10013 certain cells, all but one within 0.5 px (3/4
  // within 0.05 px: the random refinement explores sub-pixel differently).
  EXPECT_GE(static_cast<double>(agree) / both, 0.99);
}

TEST(EpiPM, AllBlackImageFailsCleanly) {
  const auto pair = test::MakeHomographyPair(cv::Size(320, 240), 1);
  EpiPMMatcher matcher(MatchingOptions{});
  const cv::Mat black(240, 320, CV_8UC3, cv::Scalar(0, 0, 0));
  const DenseWarp warp = matcher.Match({"a", pair.a, {}}, {"black", black, {}});
  EXPECT_FALSE(warp.ok());
  EXPECT_NE(warp.failure.find("pair failed"), std::string::npos) << warp.failure;
  EXPECT_EQ(cv::countNonZero(warp.cert_ab), 0);
  EXPECT_TRUE(SampleMatches(warp, SamplingOptions{}).empty());
}

TEST(EpiPM, UnrelatedImagesFail) {
  const cv::Mat a = test::ProceduralTexture(cv::Size(320, 240), 11);
  const cv::Mat b = test::ProceduralTexture(cv::Size(320, 240), 12);
  EpiPMMatcher matcher(MatchingOptions{});
  const DenseWarp warp = matcher.Match({"a", a, {}}, {"b", b, {}});
  EXPECT_FALSE(warp.ok());
}

}  // namespace
}  // namespace densesfm
