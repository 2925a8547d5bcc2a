#include "densesfm/matching/test_scenes.h"

#include <cmath>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

namespace densesfm::test {
namespace {

constexpr int kMargin = 200;  // Texture canvas margin around A, so B never samples outside.

// B(x_b) = canvas(x_a + margin), x_a = the inverse of whichever plane's H is
// consistent with its side of the split (COLMAP px throughout).
cv::Mat RenderB(const cv::Mat& canvas, cv::Size size, const TestPair& pair) {
  cv::Mat map_x(size, CV_32F), map_y(size, CV_32F);
  const Eigen::Matrix3d inv_l = pair.h_left.inverse(), inv_r = pair.h_right.inverse();
  for (int y = 0; y < size.height; ++y) {
    for (int x = 0; x < size.width; ++x) {
      const Eigen::Vector3d xb(x + 0.5, y + 0.5, 1);
      Eigen::Vector2d xa = (inv_l * xb).hnormalized();
      if (!(xa.x() < pair.split_x)) xa = (inv_r * xb).hnormalized();
      map_x.at<float>(y, x) = static_cast<float>(xa.x() + kMargin - 0.5);
      map_y.at<float>(y, x) = static_cast<float>(xa.y() + kMargin - 0.5);
    }
  }
  cv::Mat b;
  cv::remap(canvas, b, map_x, map_y, cv::INTER_CUBIC, cv::BORDER_REFLECT);
  cv::Mat noise(b.size(), CV_16SC3);
  cv::RNG rng(7);
  rng.fill(noise, cv::RNG::NORMAL, 0, 2);
  cv::Mat b16;
  b.convertTo(b16, CV_16SC3);
  b16 += noise;
  b16.convertTo(b, CV_8UC3, 0.9, 10);  // Gain and bias: ZNCC must not care.
  return b;
}

Eigen::Matrix3d PlaneHomography(const Eigen::Matrix3d& K, const Eigen::Matrix3d& R,
                                const Eigen::Vector3d& t, const Eigen::Vector3d& n, double d) {
  return K * (R + t * n.transpose() / d) * K.inverse();
}

}  // namespace

cv::Mat ProceduralTexture(cv::Size size, uint64_t seed, double contrast) {
  cv::RNG rng(seed);
  cv::Mat sum(size, CV_32F, cv::Scalar(0));
  for (double sigma : {1.0, 2.5, 6.0, 15.0}) {
    cv::Mat noise(size, CV_32F);
    rng.fill(noise, cv::RNG::NORMAL, 0, 1);
    cv::GaussianBlur(noise, noise, cv::Size(0, 0), sigma);
    cv::normalize(noise, noise, 0, 1, cv::NORM_MINMAX);
    sum += noise;
  }
  cv::normalize(sum, sum, 0, 1, cv::NORM_MINMAX);
  cv::Mat grey;
  sum.convertTo(grey, CV_8U, 255 * contrast, 128 * (1 - contrast));
  cv::Mat bgr;
  cv::cvtColor(grey, bgr, cv::COLOR_GRAY2BGR);
  return bgr;
}

TestPair MakeHomographyPair(cv::Size size, uint64_t seed) {
  const cv::Mat canvas =
      ProceduralTexture(cv::Size(size.width + 2 * kMargin, size.height + 2 * kMargin), seed);
  TestPair pair;
  pair.a = canvas(cv::Rect(kMargin, kMargin, size.width, size.height)).clone();
  const double c = std::cos(0.12), s = std::sin(0.12);
  Eigen::Matrix3d h;
  h << 1.05 * c, -s, 12, s, 0.95 * c, -8, 2e-4, -1e-4, 1;
  pair.h_left = pair.h_right = h;
  pair.b = RenderB(canvas, size, pair);
  return pair;
}

TestPair MakeCornerPair(cv::Size size, uint64_t seed) {
  const cv::Mat canvas =
      ProceduralTexture(cv::Size(size.width + 2 * kMargin, size.height + 2 * kMargin), seed);
  TestPair pair;
  pair.a = canvas(cv::Rect(kMargin, kMargin, size.width, size.height)).clone();
  const double f = 0.95 * size.width, cx = size.width / 2.0, cy = size.height / 2.0;
  Eigen::Matrix3d K;
  K << f, 0, cx, 0, f, cy, 0, 0, 1;
  const double angle = 8.0 * M_PI / 180.0;
  Eigen::Matrix3d R;
  R << std::cos(angle), 0, std::sin(angle), 0, 1, 0, -std::sin(angle), 0, std::cos(angle);
  const Eigen::Vector3d centre(-0.6, 0.1, 0.3);
  const Eigen::Vector3d t = -R * centre;
  // Walls z = 4 + 0.9x (left) and z = 4 - 0.9x (right) meet at x = 0: a corner
  // seen from inside, so neither view self-occludes.
  pair.h_left = PlaneHomography(K, R, t, Eigen::Vector3d(-0.9, 0, 1), 4.0);
  pair.h_right = PlaneHomography(K, R, t, Eigen::Vector3d(0.9, 0, 1), 4.0);
  pair.split_x = cx;
  pair.b = RenderB(canvas, size, pair);
  return pair;
}

SyntheticSceneOptions TwoSyntheticViews() {
  SyntheticSceneOptions o;
  o.num_images = 2;
  o.width = 480;
  o.height = 360;
  o.focal_length = 450;
  o.noise_sigma = 1.0;
  o.seed = 11;
  return o;
}

}  // namespace densesfm::test
