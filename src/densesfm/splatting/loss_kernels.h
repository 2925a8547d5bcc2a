#pragma once
// Row kernels of the photometric loss (loss.cc). Kept as templates on an ISA tag
// so loss_avx2.cc can instantiate the same loops with -mavx2 -mfma under a
// different symbol; loss.cc picks one at run time.

#include <cstddef>

namespace densesfm::loss_internal {

constexpr int kRadius = 5;  // 11-tap window, sigma 1.5.
constexpr int kTaps = 2 * kRadius + 1;
constexpr int kChannels = 3;  // Images are interleaved RGB.
// Zero padding on each side of an interleaved row, in values.
constexpr int kRowPad = kChannels * kRadius;

enum Isa { kGeneric = 0, kAvx2 = 1 };

// out[j] = sum_i k[i] * padded[j + 3 i]: the horizontal pass over an
// interleaved row (neighbouring pixels of one channel are 3 values apart).
template <typename T, int kIsa>
void BlurRowHorizontal(const T* __restrict padded, int n, const T* __restrict k,
                       T* __restrict out) {
  for (int j = 0; j < n; ++j) out[j] = k[0] * padded[j];
  for (int i = 1; i < kTaps; ++i) {
    const T kv = k[i];
    const T* __restrict s = padded + kChannels * i;
    for (int j = 0; j < n; ++j) out[j] += kv * s[j];
  }
}

// dst[j] += kv * src[j]: one tap of the vertical pass.
template <typename T, int kIsa>
void AccumulateRow(const T* __restrict src, T kv, int n, T* __restrict dst) {
  for (int j = 0; j < n; ++j) dst[j] += kv * src[j];
}

// Per-pixel SSIM from the five blurred moments; with d_mu set also the
// derivatives of S with respect to mu_x, E[x²] and E[xy].
template <typename T, int kIsa>
void SsimRow(const T* __restrict mx, const T* __restrict my, const T* __restrict sxx,
             const T* __restrict syy, const T* __restrict sxy, int n, T* __restrict s_out,
             T* __restrict d_mu, T* __restrict d_xx, T* __restrict d_xy) {
  const T C1 = T(0.01 * 0.01), C2 = T(0.03 * 0.03);
  for (int j = 0; j < n; ++j) {
    const T mux = mx[j], muy = my[j];
    const T A1 = T(2) * mux * muy + C1;
    const T A2 = T(2) * (sxy[j] - mux * muy) + C2;
    const T B1 = mux * mux + muy * muy + C1;
    const T B2 = (sxx[j] - mux * mux) + (syy[j] - muy * muy) + C2;
    const T inv = T(1) / (B1 * B2);
    const T S = A1 * A2 * inv;
    s_out[j] = S;
    if (d_mu != nullptr) {
      d_mu[j] = T(2) * (muy * (A2 - A1) + mux * S * (B1 - B2)) * inv;
      d_xx[j] = -S * B1 * inv;  // = -S / B2
      d_xy[j] = T(2) * A1 * inv;
    }
  }
}

// Gradient of the loss for one row: L1 sign term plus the adjoint of SSIM
// (b_* are the blurred d_* maps), scaled by -lambda / n.
template <typename T, int kIsa>
void GradientRow(const T* __restrict x, const T* __restrict y, const T* __restrict b_mu,
                 const T* __restrict b_xx, const T* __restrict b_xy, int n, T l1_scale,
                 T ssim_scale, T* __restrict out) {
  for (int j = 0; j < n; ++j) {
    const T d = x[j] - y[j];
    const T sign = d > T(0) ? T(1) : (d < T(0) ? T(-1) : T(0));
    out[j] = l1_scale * sign + ssim_scale * (b_mu[j] + T(2) * x[j] * b_xx[j] + y[j] * b_xy[j]);
  }
}

// One instantiation of the row kernels.
template <typename T>
struct RowKernels {
  void (*blur_row_horizontal)(const T*, int, const T*, T*);
  void (*accumulate_row)(const T*, T, int, T*);
  void (*ssim_row)(const T*, const T*, const T*, const T*, const T*, int, T*, T*, T*, T*);
  void (*gradient_row)(const T*, const T*, const T*, const T*, const T*, int, T, T, T*);
};

template <typename T, int kIsa>
constexpr RowKernels<T> MakeRowKernels() {
  return {&BlurRowHorizontal<T, kIsa>, &AccumulateRow<T, kIsa>, &SsimRow<T, kIsa>,
          &GradientRow<T, kIsa>};
}

// The AVX2 instantiation (loss_avx2.cc); null members when not compiled in.
RowKernels<float> Avx2FloatKernels();

}  // namespace densesfm::loss_internal
