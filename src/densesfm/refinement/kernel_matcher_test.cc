#include "densesfm/refinement/kernel_matcher.h"

#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

// Smooth random texture: blurred noise at two scales.
cv::Mat TextureImage(int width, int height, unsigned seed) {
  cv::Mat noise(height, width, CV_32F);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0.0, 1.0);
  cv::Mat coarse, fine;
  cv::GaussianBlur(noise, coarse, cv::Size(0, 0), 4.0);
  cv::GaussianBlur(noise, fine, cv::Size(0, 0), 1.5);
  cv::Mat image = 0.5f + 6.0f * (coarse - 0.5f) + 3.0f * (fine - 0.5f);
  cv::Mat out;
  image.convertTo(out, CV_8U, 255.0);
  return out;
}

// Matching an image against itself or a shifted copy: the query keypoint
// must land on the true position from a start up to 2 px away.
double MeanError(FeatureMapType type, const Eigen::Vector2d& shift) {
  const cv::Mat image = TextureImage(200, 200, 3);
  cv::Mat shifted;
  const cv::Mat transform = (cv::Mat_<double>(2, 3) << 1, 0, shift.x(), 0, 1, shift.y());
  cv::warpAffine(image, shifted, transform, image.size(), cv::INTER_CUBIC, cv::BORDER_REFLECT);
  FeatureMapOptions feature_options;
  feature_options.type = type;
  const FeatureMap reference_map = ComputeFeatureMap(feature_options, image);
  const FeatureMap query_map = ComputeFeatureMap(feature_options, shifted);
  KernelMatcherOptions options;
  options.reference_window = 1;
  MultiViewKernelMatcher matcher(options);
  double sum = 0.0;
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  constexpr int kCount = 40;
  for (int k = 0; k < kCount; ++k) {
    const Eigen::Vector2d ref(60.0 + (k % 10) * 8.3, 60.0 + (k / 10) * 8.1);
    const Eigen::Vector2d start = ref + shift + Eigen::Vector2d(u(rng), u(rng));
    const MultiViewMatch match = matcher.Match({&reference_map, ref}, {{&query_map, start}});
    EXPECT_EQ(match.reference_xy, ref);
    EXPECT_GT(match.confidence[0], 0.0);
    sum += (match.query_xy[0] - (ref + shift)).norm();
  }
  return sum / kCount;
}

TEST(KernelMatcher, FindsTrueSubpixelPosition) {
  for (const FeatureMapType type :
       {FeatureMapType::kIntensityGradient, FeatureMapType::kLocalJet, FeatureMapType::kDaisy}) {
    const double same = MeanError(type, Eigen::Vector2d::Zero());
    const double shifted = MeanError(type, Eigen::Vector2d(2.4, -1.3));
    std::printf("%s: mean error %.3f px (same image), %.3f px (shifted copy)\n",
                std::string(FeatureMapTypeName(type)).c_str(), same, shifted);
    EXPECT_LT(same, 0.2);
    EXPECT_LT(shifted, 0.25);
  }
}

TEST(KernelMatcher, ReferenceMovesToTheBestSupportedCandidate) {
  // Two queries on the reference image itself: the reference may move by an
  // integer offset within the 7 x 7 candidates, and the queries follow it.
  const cv::Mat image = TextureImage(120, 120, 4);
  const FeatureMap map = ComputeFeatureMap(FeatureMapOptions(), image);
  MultiViewKernelMatcher matcher(KernelMatcherOptions{});
  const Eigen::Vector2d ref(60.3, 59.6);
  const MultiViewMatch match = matcher.Match({&map, ref}, {{&map, ref}, {&map, ref}});
  const Eigen::Vector2d moved = match.reference_xy - ref;
  EXPECT_LE(moved.cwiseAbs().maxCoeff(), 3.0);
  EXPECT_NEAR(moved.x(), std::round(moved.x()), 1e-12);  // Integer candidate offsets.
  for (const Eigen::Vector2d& xy : match.query_xy) EXPECT_LT((xy - match.reference_xy).norm(), 0.2);
  EXPECT_NEAR(match.reference_score, match.confidence[0] + match.confidence[1], 1e-5);
}

TEST(KernelMatcher, UnmatchableQueriesKeepTheirPosition) {
  const FeatureMap map = ComputeFeatureMap(FeatureMapOptions(), TextureImage(80, 80, 6));
  MultiViewKernelMatcher matcher(KernelMatcherOptions{});
  const Eigen::Vector2d outside(-5.0, 40.0);
  const MultiViewMatch match =
      matcher.Match({&map, Eigen::Vector2d(40, 40)}, {{&map, outside}, {nullptr, outside}});
  EXPECT_EQ(match.query_xy[0], outside);
  EXPECT_EQ(match.confidence[0], 0.0);
  EXPECT_EQ(match.confidence[1], 0.0);
  const MultiViewMatch no_reference = matcher.Match({nullptr, outside}, {{&map, outside}});
  EXPECT_EQ(no_reference.reference_xy, outside);
}

TEST(KernelMatcher, OptionsCheck) {
  EXPECT_NO_THROW(KernelMatcherOptions().Check());
  const auto expect_invalid = [](auto modify) {
    KernelMatcherOptions options;
    modify(options);
    EXPECT_THROW(options.Check(), Error);
    EXPECT_THROW(MultiViewKernelMatcher{options}, Error);
  };
  expect_invalid([](KernelMatcherOptions& o) { o.search_window = 8; });
  expect_invalid([](KernelMatcherOptions& o) { o.reference_window = 0; });
  expect_invalid([](KernelMatcherOptions& o) { o.num_anchors = 1; });
  expect_invalid([](KernelMatcherOptions& o) { o.query_stride = 0; });
  expect_invalid([](KernelMatcherOptions& o) { o.kernel_temperature = 0.0; });
  expect_invalid([](KernelMatcherOptions& o) { o.gp_noise = -1.0; });
  expect_invalid([](KernelMatcherOptions& o) { o.anchor_floor = 1.0; });
  EXPECT_NEAR(KernelMatcherOptions().AnchorSpacing(), 14.0 / 6.0, 1e-12);
}

}  // namespace
}  // namespace densesfm
