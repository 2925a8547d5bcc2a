#include "densesfm/matching/sampling.h"

#include <cmath>

#include <gtest/gtest.h>

namespace densesfm {
namespace {

// A and B: 40x30 grids over 80x60 originals; B = A shifted by (+6, -4) px.
DenseWarp ShiftWarp() {
  DenseWarp w;
  w.grid_a = w.grid_b = cv::Size(40, 30);
  w.original_a = w.original_b = cv::Size(80, 60);
  w.warp_ab.create(w.grid_a, CV_32FC2);
  w.warp_ba.create(w.grid_b, CV_32FC2);
  for (int y = 0; y < 30; ++y) {
    for (int x = 0; x < 40; ++x) {
      const cv::Point2d p = w.GridToOriginalA(x, y);
      w.warp_ab.at<cv::Vec2f>(y, x) = cv::Vec2f(float(p.x + 6), float(p.y - 4));
      w.warp_ba.at<cv::Vec2f>(y, x) = cv::Vec2f(float(p.x - 6), float(p.y + 4));
    }
  }
  w.cert_ab = cv::Mat::zeros(w.grid_a, CV_32F);
  w.cert_ba = cv::Mat::zeros(w.grid_b, CV_32F);
  return w;
}

TEST(Sampling, NmsKeepsOnlyLocalMaxima) {
  cv::Mat c = cv::Mat::zeros(20, 20, CV_32F);
  c.at<float>(5, 5) = 0.9f;
  c.at<float>(5, 7) = 0.8f;   // Within radius 2 of a stronger peak: suppressed.
  c.at<float>(5, 10) = 0.7f;  // 5 px away: kept.
  c.at<float>(15, 15) = 0.6f;
  const cv::Mat n = NonMaximumSuppression(c, 2);
  EXPECT_EQ(cv::countNonZero(n), 3);
  EXPECT_FLOAT_EQ(n.at<float>(5, 5), 0.9f);
  EXPECT_FLOAT_EQ(n.at<float>(5, 7), 0.f);
  EXPECT_FLOAT_EQ(n.at<float>(5, 10), 0.7f);
  EXPECT_FLOAT_EQ(n.at<float>(15, 15), 0.6f);
}

TEST(Sampling, SecondRoundRecoversMaximaOfSuppressedNeighbours) {
  // 1-D chain 0.9 (x=0), 0.8 (x=2), 0.7 (x=4), radius 2: 0.8 is suppressed by
  // 0.9; 0.7 is only suppressed by 0.8, so the second round recovers it.
  cv::Mat c = cv::Mat::zeros(1, 8, CV_32F);
  c.at<float>(0, 0) = 0.9f;
  c.at<float>(0, 2) = 0.8f;
  c.at<float>(0, 4) = 0.7f;
  const cv::Mat n = NonMaximumSuppression(c, 2);
  EXPECT_FLOAT_EQ(n.at<float>(0, 0), 0.9f);
  EXPECT_FLOAT_EQ(n.at<float>(0, 2), 0.f);
  // SuperPoint keeps 0.7 only if it is outside the dilated first-round maxima
  // (x <= 2): x = 4 is, so it survives.
  EXPECT_FLOAT_EQ(n.at<float>(0, 4), 0.7f);
}

TEST(Sampling, MutualCheckAndThreshold) {
  DenseWarp w = ShiftWarp();
  w.cert_ab.at<float>(10, 10) = 0.9f;  // Consistent: kept.
  w.cert_ab.at<float>(10, 20) = 0.3f;  // Below threshold.
  w.cert_ab.at<float>(20, 20) = 0.8f;  // Inconsistent backward warp: dropped.
  // Corrupt the backward warp around where (20,20) lands: B grid (23, 18).
  for (int y = 16; y <= 20; ++y) {
    for (int x = 21; x <= 25; ++x) w.warp_ba.at<cv::Vec2f>(y, x) += cv::Vec2f(5, 0);
  }
  SamplingOptions options;
  options.nms_radius_grid = 2;
  options.certainty_threshold = 0.5f;
  options.mutual_check_px = 3.0;
  const auto matches = SampleMatches(w, options);
  ASSERT_EQ(matches.size(), 1u);
  EXPECT_FLOAT_EQ(matches[0].xa, 21.f);
  EXPECT_FLOAT_EQ(matches[0].ya, 21.f);
  EXPECT_FLOAT_EQ(matches[0].xb, 27.f);
  EXPECT_FLOAT_EQ(matches[0].yb, 17.f);
  EXPECT_FLOAT_EQ(matches[0].certainty, 0.9f);
  // A 2.5 px backward error passes at 3 px and fails at 2 px.
  for (int y = 16; y <= 20; ++y) {
    for (int x = 21; x <= 25; ++x) w.warp_ba.at<cv::Vec2f>(y, x) -= cv::Vec2f(2.5f, 0);
  }
  EXPECT_EQ(SampleMatches(w, options).size(), 2u);
  options.mutual_check_px = 2.0;
  EXPECT_EQ(SampleMatches(w, options).size(), 1u);
}

TEST(Sampling, BackwardSamplesAreReportedAsAToBAndCapped) {
  DenseWarp w = ShiftWarp();
  w.cert_ba.at<float>(5, 30) = 0.95f;
  w.cert_ab.at<float>(25, 5) = 0.7f;
  w.cert_ab.at<float>(25, 15) = 0.6f;
  SamplingOptions options;
  auto matches = SampleMatches(w, options);
  ASSERT_EQ(matches.size(), 3u);
  EXPECT_FLOAT_EQ(matches[0].xb, 61.f);  // B cell (30, 5) centre.
  EXPECT_FLOAT_EQ(matches[0].yb, 11.f);
  EXPECT_FLOAT_EQ(matches[0].xa, 55.f);
  EXPECT_FLOAT_EQ(matches[0].ya, 15.f);
  options.max_matches = 2;
  matches = SampleMatches(w, options);
  ASSERT_EQ(matches.size(), 2u);
  EXPECT_FLOAT_EQ(matches[1].certainty, 0.7f);
}

TEST(Sampling, NanWarpAndOutOfImageAreRejected) {
  DenseWarp w = ShiftWarp();
  w.cert_ab.at<float>(3, 3) = 0.9f;
  w.warp_ab.at<cv::Vec2f>(3, 3) = cv::Vec2f(NAN, NAN);
  w.cert_ab.at<float>(3, 39) = 0.9f;  // Lands at x = 85 > 80: outside B.
  EXPECT_TRUE(SampleMatches(w, SamplingOptions{}).empty());
  DenseWarp failed = ShiftWarp();
  failed.cert_ab.setTo(1.f);
  failed.failure = "pair failed: test";
  EXPECT_TRUE(SampleMatches(failed, SamplingOptions{}).empty());
}

TEST(Sampling, OptionsConvertMatchingPixels) {
  DenseWarp w = ShiftWarp();
  w.original_a = w.original_b = cv::Size(3200, 2400);  // 7.7 MP: radius 4.
  w.grid_a = w.grid_b = cv::Size(420, 315);
  w.match_pixel_a = w.match_pixel_b = 3200.0 / 840.0;
  MatchingOptions options;
  const SamplingOptions s = MakeSamplingOptions(options, w, 0.5f);
  EXPECT_EQ(s.nms_radius_grid, 2);
  EXPECT_FLOAT_EQ(s.certainty_threshold, 0.5f);
  EXPECT_NEAR(s.mutual_check_px, 3.0 * 3200.0 / 840.0, 1e-9);
  options.certainty_threshold = 0.2;
  options.nms_radius = 0;
  EXPECT_EQ(MakeSamplingOptions(options, w, 0.5f).nms_radius_grid, 0);
  EXPECT_FLOAT_EQ(MakeSamplingOptions(options, w, 0.5f).certainty_threshold, 0.2f);
}

}  // namespace
}  // namespace densesfm
