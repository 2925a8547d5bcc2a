#include "densesfm/splatting/loss.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <type_traits>

#include "densesfm/splatting/loss_kernels.h"
#include "densesfm/splatting/raster_kernels.h"
#include "densesfm/splatting/rasterizer.h"

namespace densesfm {
namespace {

using namespace loss_internal;

template <typename T>
const std::array<T, kTaps>& Window() {
  static const std::array<T, kTaps> w = [] {
    std::array<T, kTaps> k{};
    double sum = 0.0;
    for (int i = -kRadius; i <= kRadius; ++i) sum += std::exp(-(i * i) / (2.0 * 1.5 * 1.5));
    for (int i = -kRadius; i <= kRadius; ++i) {
      k[i + kRadius] = static_cast<T>(std::exp(-(i * i) / (2.0 * 1.5 * 1.5)) / sum);
    }
    return k;
  }();
  return w;
}

template <typename T>
const RowKernels<T>& SelectKernels() {
  static const RowKernels<T> kernels = [] {
    if constexpr (std::is_same_v<T, float>) {
      const RowKernels<float> avx2 = Avx2FloatKernels();
      if (avx2.blur_row_horizontal != nullptr && RasterizerHasAvx2()) return avx2;
    }
    return MakeRowKernels<T, kGeneric>();
  }();
  return kernels;
}

// Buffers reused across calls (one trainer calls this thousands of times).
template <typename T>
struct Workspace {
  std::array<std::vector<T>, 5> horizontal;  // Row-blurred x, y, x², y², xy.
  std::array<std::vector<T>, 3> d_ssim;      // dS/d(mu_x), dS/d(E[x²]), dS/d(E[xy]).
  std::vector<double> row_ssim, row_l1;
};

// The whole loss on interleaved images in one parallel region. A separable
// blur with zero padding is its own adjoint (the window is symmetric), so the
// backward blurs the three per-pixel derivative maps the same way. Rows are
// split statically and every per-pixel value is computed the same way for any
// thread count; row sums are added in row order.
template <typename T>
double LossAndGradient(const std::vector<T>& x, const std::vector<T>& y, int width, int height,
                       double lambda_dssim, std::vector<T>* d_x, double* ssim_sum) {
  // thread_local so concurrent trainers do not share it; bound to a
  // reference because inside the parallel region the name would denote each
  // worker thread's own (empty) instance.
  static thread_local Workspace<T> workspace;
  Workspace<T>& ws = workspace;
  const RowKernels<T>& kern = SelectKernels<T>();
  const auto& k = Window<T>();
  const int row_len = kChannels * width;
  const size_t n = x.size();
  for (auto& buf : ws.horizontal) buf.resize(n);
  if (d_x != nullptr) {
    for (auto& buf : ws.d_ssim) buf.resize(n);
    d_x->resize(n);
  }
  ws.row_ssim.assign(static_cast<size_t>(height), 0.0);
  ws.row_l1.assign(static_cast<size_t>(height), 0.0);
  const T l1_scale = static_cast<T>((1.0 - lambda_dssim) / static_cast<double>(n));
  const T ssim_scale = static_cast<T>(-lambda_dssim / static_cast<double>(n));
  auto row_of = [row_len](const std::vector<T>& v, int r) {
    return v.data() + static_cast<size_t>(r) * row_len;
  };
  auto row_of_mut = [row_len](std::vector<T>& v, int r) {
    return v.data() + static_cast<size_t>(r) * row_len;
  };

#pragma omp parallel if (raster_internal::WorthParallel(n / kChannels))
  {
    // Zero-padded input rows and vertical accumulators, per thread.
    std::array<std::vector<T>, 5> padded, acc;
    for (auto& p : padded) p.assign(static_cast<size_t>(row_len) + 2 * kRowPad, T(0));
    for (auto& a : acc) a.resize(static_cast<size_t>(row_len));
    std::vector<T> s_row(static_cast<size_t>(row_len));

    auto blur_vertical = [&](int r, int num_maps) {
      const int lo = std::max(-kRadius, -r), hi = std::min(kRadius, height - 1 - r);
      for (int m = 0; m < num_maps; ++m) {
        std::fill(acc[m].begin(), acc[m].end(), T(0));
        for (int i = lo; i <= hi; ++i) {
          kern.accumulate_row(row_of(ws.horizontal[m], r + i), k[i + kRadius], row_len,
                              acc[m].data());
        }
      }
    };

#pragma omp for schedule(static)
    for (int r = 0; r < height; ++r) {
      const T* xr = row_of(x, r);
      const T* yr = row_of(y, r);
      T* p[5];
      for (int m = 0; m < 5; ++m) p[m] = padded[m].data() + kRowPad;
      for (int j = 0; j < row_len; ++j) {
        p[0][j] = xr[j];
        p[1][j] = yr[j];
        p[2][j] = xr[j] * xr[j];
        p[3][j] = yr[j] * yr[j];
        p[4][j] = xr[j] * yr[j];
      }
      for (int m = 0; m < 5; ++m) {
        kern.blur_row_horizontal(padded[m].data(), row_len, k.data(),
                                 row_of_mut(ws.horizontal[m], r));
      }
    }

#pragma omp for schedule(static)
    for (int r = 0; r < height; ++r) {
      blur_vertical(r, 5);
      const bool grad = d_x != nullptr;
      kern.ssim_row(acc[0].data(), acc[1].data(), acc[2].data(), acc[3].data(), acc[4].data(),
                    row_len, s_row.data(), grad ? row_of_mut(ws.d_ssim[0], r) : nullptr,
                    grad ? row_of_mut(ws.d_ssim[1], r) : nullptr,
                    grad ? row_of_mut(ws.d_ssim[2], r) : nullptr);
      double s = 0.0, l1 = 0.0;
      const T* xr = row_of(x, r);
      const T* yr = row_of(y, r);
      for (int j = 0; j < row_len; ++j) {
        s += s_row[j];
        l1 += std::abs(xr[j] - yr[j]);
      }
      ws.row_ssim[r] = s;
      ws.row_l1[r] = l1;
    }

    if (d_x != nullptr) {
      // The forward's row blurs are no longer needed: reuse them.
#pragma omp for schedule(static)
      for (int r = 0; r < height; ++r) {
        for (int m = 0; m < 3; ++m) {
          std::copy_n(row_of(ws.d_ssim[m], r), row_len, padded[m].data() + kRowPad);
          kern.blur_row_horizontal(padded[m].data(), row_len, k.data(),
                                   row_of_mut(ws.horizontal[m], r));
        }
      }
#pragma omp for schedule(static)
      for (int r = 0; r < height; ++r) {
        blur_vertical(r, 3);
        kern.gradient_row(row_of(x, r), row_of(y, r), acc[0].data(), acc[1].data(), acc[2].data(),
                          row_len, l1_scale, ssim_scale, row_of_mut(*d_x, r));
      }
    }
  }
  double ssim = 0.0, l1 = 0.0;
  for (int r = 0; r < height; ++r) {
    ssim += ws.row_ssim[r];
    l1 += ws.row_l1[r];
  }
  if (ssim_sum != nullptr) *ssim_sum = ssim;
  const double dn = static_cast<double>(n);
  return (1 - lambda_dssim) * l1 / dn + lambda_dssim * (1.0 - ssim / dn);
}

}  // namespace

template <typename T>
T PhotometricLoss(const std::vector<T>& rendered, const std::vector<T>& target, int width,
                  int height, double lambda_dssim, std::vector<T>* d_rendered) {
  return static_cast<T>(
      LossAndGradient(rendered, target, width, height, lambda_dssim, d_rendered, nullptr));
}

template <typename T>
T MeanSsim(const std::vector<T>& a, const std::vector<T>& b, int width, int height) {
  double ssim = 0.0;
  LossAndGradient(a, b, width, height, 1.0, static_cast<std::vector<T>*>(nullptr), &ssim);
  return static_cast<T>(ssim / static_cast<double>(a.size()));
}

template float PhotometricLoss(const std::vector<float>&, const std::vector<float>&, int, int,
                               double, std::vector<float>*);
template double PhotometricLoss(const std::vector<double>&, const std::vector<double>&, int, int,
                                double, std::vector<double>*);
template float MeanSsim(const std::vector<float>&, const std::vector<float>&, int, int);
template double MeanSsim(const std::vector<double>&, const std::vector<double>&, int, int);

}  // namespace densesfm
