#include "densesfm/splatting/loss.h"

#include <random>

#include <gtest/gtest.h>

namespace densesfm {
namespace {

TEST(PhotometricLoss, IdenticalImagesHaveZeroLossAndSsimOne) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<double> a(3 * 19 * 13);
  for (double& v : a) v = u(rng);
  EXPECT_NEAR(PhotometricLoss(a, a, 19, 13, 0.2, static_cast<std::vector<double>*>(nullptr)), 0.0,
              1e-12);
  EXPECT_NEAR(MeanSsim(a, a, 19, 13), 1.0, 1e-12);
  // A constant offset: L1 is exactly the offset.
  std::vector<double> b = a;
  for (double& v : b) v += 0.1;
  EXPECT_NEAR(PhotometricLoss(b, a, 19, 13, 0.0, static_cast<std::vector<double>*>(nullptr)), 0.1,
              1e-12);
}

TEST(PhotometricLoss, GradientMatchesFiniteDifferences) {
  const int w = 23, h = 17;
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<double> x(3 * w * h), y(3 * w * h);
  for (double& v : x) v = u(rng);
  for (double& v : y) v = u(rng);
  std::vector<double> grad;
  PhotometricLoss(x, y, w, h, 0.2, &grad);
  const double eps = 1e-6;
  double max_grad = 0.0;
  for (size_t i = 0; i < x.size(); i += 29) {
    std::vector<double> xp = x, xm = x;
    xp[i] += eps;
    xm[i] -= eps;
    const double fd = (PhotometricLoss(xp, y, w, h, 0.2, static_cast<std::vector<double>*>(nullptr)) -
                       PhotometricLoss(xm, y, w, h, 0.2, static_cast<std::vector<double>*>(nullptr))) /
                      (2 * eps);
    EXPECT_NEAR(grad[i], fd, 1e-8 + 1e-5 * std::abs(fd)) << "pixel value " << i;
    max_grad = std::max(max_grad, std::abs(grad[i]));
  }
  EXPECT_GT(max_grad, 1e-5);
  // The SSIM part alone (no L1 kinks).
  PhotometricLoss(x, y, w, h, 1.0, &grad);
  for (size_t i = 3; i < x.size(); i += 37) {
    std::vector<double> xp = x, xm = x;
    xp[i] += eps;
    xm[i] -= eps;
    const double fd = (PhotometricLoss(xp, y, w, h, 1.0, static_cast<std::vector<double>*>(nullptr)) -
                       PhotometricLoss(xm, y, w, h, 1.0, static_cast<std::vector<double>*>(nullptr))) /
                      (2 * eps);
    EXPECT_NEAR(grad[i], fd, 1e-9 + 1e-5 * std::abs(fd));
  }
}

}  // namespace
}  // namespace densesfm
