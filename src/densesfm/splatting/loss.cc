#include "densesfm/splatting/loss.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "densesfm/splatting/raster_kernels.h"

namespace densesfm {
namespace {

constexpr int kRadius = 5;  // 11 taps.

template <typename T>
std::array<T, 2 * kRadius + 1> Window() {
  std::array<T, 2 * kRadius + 1> w{};
  double sum = 0.0;
  for (int i = -kRadius; i <= kRadius; ++i) sum += std::exp(-(i * i) / (2.0 * 1.5 * 1.5));
  for (int i = -kRadius; i <= kRadius; ++i) {
    w[i + kRadius] = static_cast<T>(std::exp(-(i * i) / (2.0 * 1.5 * 1.5)) / sum);
  }
  return w;
}

// Separable blur with zero padding. The window is symmetric, so this is also
// its own adjoint (used by the backward). Both passes run the taps in the
// outer loop over a zero-padded row so the inner loop is a plain vectorisable
// multiply-add; rows are split statically over threads (per-pixel results do
// not depend on the thread count).
template <typename T>
void Blur(const std::vector<T>& in, int w, int h, std::vector<T>* tmp, std::vector<T>* out) {
  static const auto k = Window<T>();
  tmp->resize(in.size());
  out->resize(in.size());
#pragma omp parallel if (raster_internal::WorthParallel(in.size()))
  {
    std::vector<T> padded(static_cast<size_t>(w) + 2 * kRadius, T(0));
#pragma omp for schedule(static)
    for (int y = 0; y < h; ++y) {
      const T* row = &in[static_cast<size_t>(y) * w];
      std::copy(row, row + w, padded.begin() + kRadius);
      T* dst = &(*tmp)[static_cast<size_t>(y) * w];
      const T* src = padded.data();
      for (int x = 0; x < w; ++x) dst[x] = k[0] * src[x];
      for (int i = 1; i <= 2 * kRadius; ++i) {
        const T kv = k[i];
        const T* s = src + i;
        for (int x = 0; x < w; ++x) dst[x] += kv * s[x];
      }
    }
#pragma omp for schedule(static)
    for (int y = 0; y < h; ++y) {
      T* dst = &(*out)[static_cast<size_t>(y) * w];
      for (int x = 0; x < w; ++x) dst[x] = T(0);
      const int lo = std::max(-kRadius, -y), hi = std::min(kRadius, h - 1 - y);
      for (int i = lo; i <= hi; ++i) {
        const T kv = k[i + kRadius];
        const T* src = &(*tmp)[static_cast<size_t>(y + i) * w];
        for (int x = 0; x < w; ++x) dst[x] += kv * src[x];
      }
    }
  }
}

// SSIM sum over one channel plane; when grad is set, writes d(sum S)/dx.
template <typename T>
T SsimPlane(const std::vector<T>& x, const std::vector<T>& y, int w, int h, std::vector<T>* grad) {
  const size_t n = x.size();
  std::vector<T> tmp, mx, my, sxx, syy, sxy, prod(n);
  Blur(x, w, h, &tmp, &mx);
  Blur(y, w, h, &tmp, &my);
  for (size_t i = 0; i < n; ++i) prod[i] = x[i] * x[i];
  Blur(prod, w, h, &tmp, &sxx);
  for (size_t i = 0; i < n; ++i) prod[i] = y[i] * y[i];
  Blur(prod, w, h, &tmp, &syy);
  for (size_t i = 0; i < n; ++i) prod[i] = x[i] * y[i];
  Blur(prod, w, h, &tmp, &sxy);
  const T C1 = T(0.01 * 0.01), C2 = T(0.03 * 0.03);
  std::vector<T> d_mu, d_xx, d_xy;
  if (grad != nullptr) {
    d_mu.resize(n);
    d_xx.resize(n);
    d_xy.resize(n);
  }
  // Per-row sums added in row order: the total is independent of threads.
  std::vector<double> row_sum(static_cast<size_t>(h), 0.0);
#pragma omp parallel for schedule(static) if (raster_internal::WorthParallel(n))
  for (int row = 0; row < h; ++row) {
    double sum = 0.0;
    for (size_t i = static_cast<size_t>(row) * w; i < static_cast<size_t>(row + 1) * w; ++i) {
      const T mux = mx[i], muy = my[i];
      const T A1 = T(2) * mux * muy + C1;
      const T A2 = T(2) * (sxy[i] - mux * muy) + C2;
      const T B1 = mux * mux + muy * muy + C1;
      const T B2 = (sxx[i] - mux * mux) + (syy[i] - muy * muy) + C2;
      const T S = A1 * A2 / (B1 * B2);
      sum += S;
      if (grad != nullptr) {
        const T inv = T(1) / (B1 * B2);
        d_mu[i] = T(2) * (muy * (A2 - A1) + mux * S * (B1 - B2)) * inv;
        d_xx[i] = -S / B2;
        d_xy[i] = T(2) * A1 * inv;
      }
    }
    row_sum[static_cast<size_t>(row)] = sum;
  }
  double total = 0.0;
  for (double v : row_sum) total += v;
  if (grad != nullptr) {
    std::vector<T> b_mu, b_xx, b_xy;
    Blur(d_mu, w, h, &tmp, &b_mu);
    Blur(d_xx, w, h, &tmp, &b_xx);
    Blur(d_xy, w, h, &tmp, &b_xy);
    grad->resize(n);
    for (size_t i = 0; i < n; ++i) {
      (*grad)[i] = b_mu[i] + T(2) * x[i] * b_xx[i] + y[i] * b_xy[i];
    }
  }
  return static_cast<T>(total);
}

template <typename T>
void SplitChannel(const std::vector<T>& img, int c, std::vector<T>* plane) {
  plane->resize(img.size() / 3);
  for (size_t i = 0; i < plane->size(); ++i) (*plane)[i] = img[3 * i + c];
}

}  // namespace

template <typename T>
T PhotometricLoss(const std::vector<T>& rendered, const std::vector<T>& target, int width,
                  int height, double lambda_dssim, std::vector<T>* d_rendered) {
  const size_t n = rendered.size();
  const T inv_n = T(1) / static_cast<T>(n);
  const T l1_weight = T(1 - lambda_dssim);
  double l1 = 0.0;
  if (d_rendered != nullptr) d_rendered->resize(n);
  for (size_t i = 0; i < n; ++i) {
    const T d = rendered[i] - target[i];
    l1 += std::abs(d);
    if (d_rendered != nullptr) {
      (*d_rendered)[i] = d > T(0) ? l1_weight * inv_n : (d < T(0) ? -l1_weight * inv_n : T(0));
    }
  }
  double ssim = 0.0;
  std::vector<T> px, py, g;
  for (int c = 0; c < 3; ++c) {
    SplitChannel(rendered, c, &px);
    SplitChannel(target, c, &py);
    ssim += SsimPlane(px, py, width, height, d_rendered != nullptr ? &g : nullptr);
    if (d_rendered != nullptr) {
      const T scale = -T(lambda_dssim) * inv_n;
      for (size_t i = 0; i < g.size(); ++i) (*d_rendered)[3 * i + c] += scale * g[i];
    }
  }
  return static_cast<T>((1 - lambda_dssim) * l1 / n + lambda_dssim * (1.0 - ssim / n));
}

template <typename T>
T MeanSsim(const std::vector<T>& a, const std::vector<T>& b, int width, int height) {
  double ssim = 0.0;
  std::vector<T> px, py;
  for (int c = 0; c < 3; ++c) {
    SplitChannel(a, c, &px);
    SplitChannel(b, c, &py);
    ssim += SsimPlane(px, py, width, height, static_cast<std::vector<T>*>(nullptr));
  }
  return static_cast<T>(ssim / a.size());
}

template float PhotometricLoss(const std::vector<float>&, const std::vector<float>&, int, int,
                               double, std::vector<float>*);
template double PhotometricLoss(const std::vector<double>&, const std::vector<double>&, int, int,
                                double, std::vector<double>*);
template float MeanSsim(const std::vector<float>&, const std::vector<float>&, int, int);
template double MeanSsim(const std::vector<double>&, const std::vector<double>&, int, int);

}  // namespace densesfm
