#include "densesfm/refinement/feature_map.h"

#include <cmath>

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
        const float* f = map.Pixel(col, row);
        double norm2 = 0.0;
        for (int c = 0; c < map.channels(); ++c) norm2 += f[c] * f[c];
        EXPECT_NEAR(norm2, 1.0, 1e-3) << FeatureMapTypeName(type) << " " << col << "," << row;
      }
    }
  }
}

TEST(FeatureMap, BilinearSamplingUsesColmapPixelCentres) {
  FeatureMapOptions options;
  const FeatureMap map = ComputeFeatureMap(options, NoiseImage(32, 32));
  std::vector<float> sample(static_cast<size_t>(map.channels()));
  map.Sample(5.5, 7.5, sample.data());  // Centre of pixel (col 5, row 7).
  for (int c = 0; c < map.channels(); ++c) EXPECT_FLOAT_EQ(sample[c], map.Pixel(5, 7)[c]);
  map.Sample(6.0, 7.5, sample.data());  // Halfway to column 6.
  for (int c = 0; c < map.channels(); ++c) {
    EXPECT_NEAR(sample[c], 0.5f * (map.Pixel(5, 7)[c] + map.Pixel(6, 7)[c]), 1e-6f);
  }
  map.Sample(-3.0, 100.0, sample.data());  // Clamped to the bottom-left pixel.
  for (int c = 0; c < map.channels(); ++c) EXPECT_FLOAT_EQ(sample[c], map.Pixel(0, 31)[c]);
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
  for (int c = 0; c < a.channels(); ++c) EXPECT_NEAR(a.Pixel(9, 9)[c], b.Pixel(9, 9)[c], 1e-4f);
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
  EXPECT_NO_THROW(options.Check());
}

}  // namespace
}  // namespace densesfm
