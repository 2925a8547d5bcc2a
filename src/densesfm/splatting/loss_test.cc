#include "densesfm/splatting/loss.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>
#include <omp.h>

#include "densesfm/splatting/raster_kernels.h"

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
    const double fd =
        (PhotometricLoss(xp, y, w, h, 0.2, static_cast<std::vector<double>*>(nullptr)) -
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
    const double fd =
        (PhotometricLoss(xp, y, w, h, 1.0, static_cast<std::vector<double>*>(nullptr)) -
         PhotometricLoss(xm, y, w, h, 1.0, static_cast<std::vector<double>*>(nullptr))) /
        (2 * eps);
    EXPECT_NEAR(grad[i], fd, 1e-9 + 1e-5 * std::abs(fd));
  }
}

// The float path (AVX2 when available, rows split over threads) against the
// double reference, and identical for 1 and 2 threads.
TEST(PhotometricLoss, FloatPathMatchesDoubleAndIsThreadIndependent) {
  const int w = 67, h = 41;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<double> xd(3 * w * h), yd(3 * w * h);
  for (double& v : xd) v = u(rng);
  for (double& v : yd) v = u(rng);
  const std::vector<float> xf(xd.begin(), xd.end()), yf(yd.begin(), yd.end());
  std::vector<double> gd;
  const double ld = PhotometricLoss(xd, yd, w, h, 0.2, &gd);
  auto run = [&](int threads, std::vector<float>* grad) {
    const int saved = omp_get_max_threads();
    const size_t saved_work = raster_internal::MinParallelWork();
    raster_internal::MinParallelWork() = 1;
    omp_set_num_threads(threads);
    const float loss = PhotometricLoss(xf, yf, w, h, 0.2, grad);
    omp_set_num_threads(saved);
    raster_internal::MinParallelWork() = saved_work;
    return loss;
  };
  std::vector<float> g1, g2;
  const float l1 = run(1, &g1), l2 = run(2, &g2);
  EXPECT_EQ(l1, l2);
  EXPECT_EQ(g1, g2);
  EXPECT_NEAR(l1, ld, 1e-5 * ld);
  double max_abs = 0, max_err = 0;
  for (size_t i = 0; i < gd.size(); ++i) {
    max_abs = std::max(max_abs, std::abs(gd[i]));
    max_err = std::max(max_err, std::abs(gd[i] - g1[i]));
  }
  EXPECT_LT(max_err, 1e-4 * max_abs);
  EXPECT_NEAR(MeanSsim(xf, yf, w, h), MeanSsim(xd, yd, w, h), 1e-5);
}

}  // namespace
}  // namespace densesfm
