#include "densesfm/refinement/feature_map.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

cv::Mat NoiseImage(int width, int height) {
  cv::Mat noise(height, width, CV_32F);
  cv::RNG rng(5);
  rng.fill(noise, cv::RNG::UNIFORM, 0.0, 1.0);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 2.0);
  cv::Mat image;
  cv::normalize(noise, noise, 0.0, 1.0, cv::NORM_MINMAX);
  cv::Mat grey;
  noise.convertTo(grey, CV_8U, 255.0);
  cv::cvtColor(grey, image, cv::COLOR_GRAY2BGR);
  return image;
}

TEST(FeatureMap, UnitNormChannelsForEveryType) {
  const cv::Mat image = NoiseImage(64, 48);
  for (const FeatureMapType type :
       {FeatureMapType::kIntensityGradient, FeatureMapType::kLocalJet, FeatureMapType::kDaisy}) {
    FeatureMapOptions options;
    options.type = type;
    const FeatureMap map = ComputeFeatureMap(options, image);
    EXPECT_EQ(map.width(), 64);
    EXPECT_EQ(map.height(), 48);
    EXPECT_EQ(map.channels(), options.NumChannels());
    EXPECT_EQ(FeatureMapTypeFromName(FeatureMapTypeName(type)), type);
    for (int row = 0; row < map.height(); row += 7) {
      for (int col = 0; col < map.width(); col += 5) {
        std::vector<float> f(static_cast<size_t>(map.channels()));
        map.GetPixel(col, row, f.data());
        double norm2 = 0.0;
        for (int c = 0; c < map.channels(); ++c) norm2 += f[c] * f[c];
        // int8 storage: each value within 0.4 % of the pixel's largest.
        EXPECT_NEAR(norm2, 1.0, 2e-2) << FeatureMapTypeName(type) << " " << col << "," << row;
      }
    }
  }
}

TEST(FeatureMap, BilinearSamplingUsesColmapPixelCentres) {
  FeatureMapOptions options;
  const FeatureMap map = ComputeFeatureMap(options, NoiseImage(32, 32));
  const auto n = static_cast<size_t>(map.channels());
  std::vector<float> sample(n), p57(n), p67(n), p031(n);
  map.GetPixel(5, 7, p57.data());
  map.GetPixel(6, 7, p67.data());
  map.GetPixel(0, 31, p031.data());
  map.Sample(5.5, 7.5, sample.data());  // Centre of pixel (col 5, row 7).
  for (size_t c = 0; c < n; ++c) EXPECT_FLOAT_EQ(sample[c], p57[c]);
  map.Sample(6.0, 7.5, sample.data());  // Halfway to column 6.
  for (size_t c = 0; c < n; ++c) EXPECT_NEAR(sample[c], 0.5f * (p57[c] + p67[c]), 1e-6f);
  map.Sample(-3.0, 100.0, sample.data());  // Clamped to the bottom-left pixel.
  for (size_t c = 0; c < n; ++c) EXPECT_FLOAT_EQ(sample[c], p031[c]);
  EXPECT_TRUE(map.Contains(0.0, 32.0));
  EXPECT_FALSE(map.Contains(32.1, 1.0));
}

TEST(FeatureMap, AcceptsGreyAndFloatImages) {
  const cv::Mat colour = NoiseImage(20, 20);
  cv::Mat grey, grey_float;
  cv::cvtColor(colour, grey, cv::COLOR_BGR2GRAY);
  grey.convertTo(grey_float, CV_32F, 1.0 / 255.0);
  const FeatureMapOptions options;
  const FeatureMap a = ComputeFeatureMap(options, grey);
  const FeatureMap b = ComputeFeatureMap(options, grey_float);
  const auto n = static_cast<size_t>(a.channels());
  std::vector<float> pa(n), pb(n);
  a.GetPixel(9, 9, pa.data());
  b.GetPixel(9, 9, pb.data());
  // One int8 step (1/127 of the largest value) at most.
  for (size_t c = 0; c < n; ++c) EXPECT_NEAR(pa[c], pb[c], 1e-2f);
}

TEST(FeatureMap, QuantisedStorageRoundTrips) {
  FeatureMap map(2, 1, 4);
  const float values[4] = {0.5f, -0.25f, 0.1f, 0.0f};
  map.SetPixel(1, 0, values);
  float out[4];
  map.GetPixel(1, 0, out);
  for (int c = 0; c < 4; ++c) EXPECT_NEAR(out[c], values[c], 0.5f / 254.0f + 1e-7f);
  EXPECT_FLOAT_EQ(out[0], 0.5f);  // The largest value is exact.
  map.GetPixel(0, 0, out);
  for (int c = 0; c < 4; ++c) EXPECT_EQ(out[c], 0.0f);
  EXPECT_EQ(map.MemoryBytes(), 2u * 4u + 2u * sizeof(float));
}

TEST(FeatureMap, DescribesLargeImagesDownscaledAndMapsPositions) {
  cv::Mat grey;
  cv::cvtColor(NoiseImage(200, 100), grey, cv::COLOR_BGR2GRAY);
  grey.convertTo(grey, CV_32F, 1.0 / 255.0);
  FeatureMapOptions options;
  options.max_image_size = 100;
  const FeatureMap map = ComputeFeatureMap(options, grey);
  ASSERT_EQ(map.width(), 100);
  ASSERT_EQ(map.height(), 50);
  EXPECT_DOUBLE_EQ(map.scale_x(), 0.5);
  EXPECT_DOUBLE_EQ(map.scale_y(), 0.5);
  EXPECT_DOUBLE_EQ(map.ToMapX(50.0), 25.0);
  EXPECT_DOUBLE_EQ(map.FromMapY(map.ToMapY(33.3)), 33.3);
  // Same descriptors as describing the area-downscaled image at full size.
  cv::Mat small;
  cv::resize(grey, small, cv::Size(100, 50), 0.0, 0.0, cv::INTER_AREA);
  options.max_image_size = 0;
  const FeatureMap direct = ComputeFeatureMap(options, small);
  EXPECT_DOUBLE_EQ(direct.scale_x(), 1.0);
  std::vector<float> a(static_cast<size_t>(map.channels())), b(a.size());
  for (int row = 0; row < 50; row += 7) {
    for (int col = 0; col < 100; col += 9) {
      map.GetPixel(col, row, a.data());
      direct.GetPixel(col, row, b.data());
      for (size_t c = 0; c < a.size(); ++c) ASSERT_EQ(a[c], b[c]) << col << "," << row;
    }
  }
  // Images within the limit keep their size.
  options.max_image_size = 200;
  EXPECT_EQ(ComputeFeatureMap(options, grey).width(), 200);
}

TEST(FeatureMap, BadInputAndOptionsThrow) {
  const FeatureMapOptions options;
  EXPECT_THROW(ComputeFeatureMap(options, cv::Mat()), Error);
  EXPECT_THROW(ComputeFeatureMap(options, cv::Mat(8, 8, CV_8UC2, cv::Scalar(0))), Error);
  EXPECT_THROW(ComputeFeatureMap(options, cv::Mat(8, 8, CV_64F, cv::Scalar(0))), Error);
  EXPECT_THROW(FeatureMapTypeFromName("sift"), Error);
  FeatureMapOptions bad;
  bad.base_sigma = 0.1;
  EXPECT_THROW(bad.Check(), Error);
  FeatureMapOptions tiny;
  tiny.max_image_size = 8;
  EXPECT_THROW(tiny.Check(), Error);
  EXPECT_NO_THROW(options.Check());
}

}  // namespace
}  // namespace densesfm
