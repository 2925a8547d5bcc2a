#include "densesfm/matching/learned_matcher.h"

#include <cmath>

#include <gtest/gtest.h>

#include "densesfm/matching/matching_options.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

TEST(LearnedMatcher, ParsesMatcherNames) {
  EXPECT_EQ(ParseMatcherName("epipm").kind, MatcherName::Kind::kEpiPM);
  const MatcherName t = ParseMatcherName("torchscript:models/roma.pt");
  EXPECT_EQ(t.kind, MatcherName::Kind::kTorchScript);
  EXPECT_EQ(t.path, "models/roma.pt");
  EXPECT_THROW(ParseMatcherName("torchscript:"), Error);
  EXPECT_THROW(ParseMatcherName("roma"), Error);
  MatchingOptions options;
  options.matcher = "sift";
  EXPECT_THROW(options.Check(), Error);
}

TEST(LearnedMatcher, ReadsSidecarAndRejectsBadOnes) {
  const auto dir = testing::MakeScratchDir();
  WriteFileAtomically(dir / "m.json",
                      R"({"width": 560, "height": 420, "symmetric": true, "attenuation": 0.5,
                          "sample_threshold": 0.2, "mean": [0.5, 0.5, 0.5]})");
  const LearnedMatcherConfig c = ReadLearnedMatcherConfig(dir / "m.json");
  EXPECT_EQ(c.width, 560);
  EXPECT_EQ(c.height, 420);
  EXPECT_TRUE(c.symmetric);
  EXPECT_FLOAT_EQ(c.attenuation, 0.5f);
  EXPECT_FLOAT_EQ(c.sample_threshold, 0.2f);
  EXPECT_FLOAT_EQ(c.mean[1], 0.5f);
  EXPECT_FLOAT_EQ(c.std[2], 0.225f);  // ImageNet default kept.
  for (const char* bad : {R"({"height": 10})", R"({"width": 64, "height": 64, "std": [1, 0, 1]})",
                          R"({"width": 64, "height": "x"})", "{not json"}) {
    WriteFileAtomically(dir / "bad.json", bad);
    try {
      ReadLearnedMatcherConfig(dir / "bad.json");
      ADD_FAILURE() << "accepted " << bad;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("bad.json"), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(ReadLearnedMatcherConfig(dir / "missing.json"), Error);
}

TEST(LearnedMatcher, InputIsImageNetNormalisedRgb) {
  LearnedMatcherConfig c;
  c.width = 16;
  c.height = 12;
  const cv::Mat bgr(30, 40, CV_8UC3, cv::Scalar(10, 128, 250));
  const cv::Mat in = PrepareNetworkInput(bgr, c);
  ASSERT_EQ(in.type(), CV_32FC3);
  ASSERT_EQ(in.size(), cv::Size(16, 12));
  const cv::Vec3f v = in.at<cv::Vec3f>(5, 7);
  EXPECT_NEAR(v[0], (250 / 255.0 - 0.485) / 0.229, 1e-5);  // R first.
  EXPECT_NEAR(v[1], (128 / 255.0 - 0.456) / 0.224, 1e-5);
  EXPECT_NEAR(v[2], (10 / 255.0 - 0.406) / 0.225, 1e-5);
}

TEST(LearnedMatcher, HalfPixelBilinearMatchesPyTorch) {
  // F.interpolate([[0, 1]], size=4, mode="bilinear", align_corners=False)
  // = [0, 0.25, 0.75, 1] along each axis.
  const cv::Mat src = (cv::Mat_<float>(1, 2) << 0.f, 1.f);
  const cv::Mat up = ResizeBilinearHalfPixel(src, cv::Size(4, 2));
  const float expected[4] = {0.f, 0.25f, 0.75f, 1.f};
  for (int y = 0; y < 2; ++y) {
    for (int x = 0; x < 4; ++x) EXPECT_FLOAT_EQ(up.at<float>(y, x), expected[x]);
  }
}

TEST(LearnedMatcher, PostprocessingFollowsRoma) {
  LearnedMatcherConfig c;
  c.width = 8;
  c.height = 4;
  c.attenuation = 0.5f;
  NetworkDirection d;
  d.flow = cv::Mat(2, 4, CV_32FC2);
  d.logits = cv::Mat(2, 4, CV_32F, cv::Scalar(1.f));
  d.coarse_logits = (cv::Mat_<float>(1, 1) << -2.f);  // Upsamples to -2 everywhere.
  for (int x = 0; x < 4; ++x) {
    d.flow.at<cv::Vec2f>(0, x) = cv::Vec2f(-1.f + 0.5f * x, 0.f);
    d.flow.at<cv::Vec2f>(1, x) = cv::Vec2f(0.25f, x == 3 ? 1.5f : -0.5f);
  }
  NetworkDirection none = d;
  none.coarse_logits.release();
  const DenseWarp w = PostprocessNetworkOutput(d, none, c, cv::Size(100, 50), cv::Size(200, 80));
  EXPECT_EQ(w.grid_a, cv::Size(4, 2));
  EXPECT_DOUBLE_EQ(w.match_pixel_a, 100.0 / 8);
  EXPECT_DOUBLE_EQ(w.match_pixel_b, 200.0 / 8);
  // Logit 1 - 0.5 * (-2) = 2 with attenuation; 1 without (no coarse output).
  const float attenuated = 1.f / (1.f + std::exp(-2.f)), plain = 1.f / (1.f + std::exp(-1.f));
  for (int x = 0; x < 4; ++x) {
    // B is 200x80: x_px = 100 (x_n + 1), y_px = 40 (y_n + 1).
    EXPECT_FLOAT_EQ(w.warp_ab.at<cv::Vec2f>(0, x)[0], 100.f * (0.5f * x));
    EXPECT_FLOAT_EQ(w.warp_ab.at<cv::Vec2f>(0, x)[1], 40.f);
    EXPECT_FLOAT_EQ(w.cert_ab.at<float>(0, x), attenuated);
    EXPECT_FLOAT_EQ(w.cert_ba.at<float>(0, x), plain);
    // A is 100x50 for the B->A direction.
    EXPECT_FLOAT_EQ(w.warp_ba.at<cv::Vec2f>(0, x)[0], 50.f * (0.5f * x));
  }
  // |y_n| = 1.5 > 1: certainty 0 and the flow clamped to the edge.
  EXPECT_EQ(w.cert_ab.at<float>(1, 3), 0.f);
  EXPECT_FLOAT_EQ(w.warp_ab.at<cv::Vec2f>(1, 3)[1], 80.f);
  EXPECT_FLOAT_EQ(w.warp_ab.at<cv::Vec2f>(1, 2)[1], 20.f);
  EXPECT_FLOAT_EQ(w.cert_ab.at<float>(1, 2), attenuated);
}

TEST(LearnedMatcher, TorchScriptMatcherWithoutTorchIsAClearError) {
  if (HaveTorchMatcher()) GTEST_SKIP() << "built with LibTorch (see matching_torch_test)";
  EXPECT_THROW(CreateTorchScriptMatcher("model.pt", 1), Error);
}

}  // namespace
}  // namespace densesfm
