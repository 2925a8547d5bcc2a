#pragma once
// Per-tile raster loops shared by the forward, backward and visibility passes.
// Tile buffers are planar (channel-major) with kTileSize * kTileSize lanes.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>

#include "densesfm/splatting/rasterizer.h"

namespace densesfm::raster_internal {

constexpr int kTilePixels = kTileSize * kTileSize;
constexpr double kMaxAlpha = 0.99;
constexpr double kMinAlpha = 1.0 / 255.0;
constexpr double kMinTransmittance = 1e-4;

// Parallel regions only above this much work (Gaussians, pixels or tile
// entries): on a loaded 2-core machine every OpenMP barrier can cost
// milliseconds, which made tiny test scenes 20x slower with 2 threads than
// with 1. Results do not depend on the thread count, so this is only about
// speed; tests lower it to exercise the parallel paths.
inline size_t& MinParallelWork() {
  static size_t value = 16384;
  return value;
}
inline bool WorthParallel(size_t work) { return work >= MinParallelWork(); }

// Tile geometry: pixel origin and size (edge tiles are partial).
struct TileRect {
  int x0, y0, w, h;
};

// Gaussian weight exponent at pixel centre (x + 0.5, y + 0.5).
template <typename T>
inline T Power(const Splat<T>& s, int x, int y, T* dx_out, T* dy_out) {
  const T dx = s.u - (T(x) + T(0.5));
  const T dy = s.v - (T(y) + T(0.5));
  *dx_out = dx;
  *dy_out = dy;
  return T(-0.5) * (s.conic[0] * dx * dx + s.conic[2] * dy * dy) - s.conic[1] * dx * dy;
}

// Tight culling: the pixels where a splat's alpha can reach kMinAlpha form
// the ellipse 0.5 (a dx² + c dy²) + b dx dy <= log(255 opacity), usually much
// smaller than its 3-sigma box. The kernels still test every pixel exactly;
// these bounds only skip rows and 8-lane halves that would fail the test, so
// they are padded (threshold and one pixel) to stay conservative under
// rounding and never change a result.
// log(255 opacity), padded: alpha >= 1/255 needs Mahalanobis² <= 2 * this.
// The projection's drawing box and the kernels' culling both use it.
template <typename T>
T PaddedAlphaThreshold(T opacity) {
  return std::log(T(1) / T(kMinAlpha) * opacity) + T(1e-3);
}

// Fills the splat's alpha_threshold and row_extent from its conic and
// opacity (every splat the kernels read must have them).
template <typename T>
void SetAlphaSupport(Splat<T>* s) {
  s->alpha_threshold = PaddedAlphaThreshold(s->opacity);
  const T a = s->conic[0], b = s->conic[1], c = s->conic[2];
  const T det = a * c - b * b;
  s->row_extent = (a > T(0) && det > T(0) && s->alpha_threshold >= T(0))
                      ? std::sqrt(T(2) * a * s->alpha_threshold / det)
                      : T(-1);
}

template <typename T>
struct AlphaSupport {
  T threshold = T(0);  // PaddedAlphaThreshold; < 0: the splat is invisible.
  explicit AlphaSupport(const Splat<T>& s) : threshold(s.alpha_threshold) {}
  bool Visible() const { return threshold >= T(0); }
  // Narrows the row range [*y_lo, *y_hi] (pixel rows); false when empty.
  bool Rows(const Splat<T>& s, int* y_lo, int* y_hi) const {
    const T ext = s.row_extent;
    if (!(ext >= T(0))) return *y_lo <= *y_hi;  // Degenerate: no narrowing.
    const T lo = std::floor(s.v - T(0.5) - ext) - T(1), hi = std::ceil(s.v - T(0.5) + ext) + T(1);
    if (lo > T(*y_lo)) *y_lo = static_cast<int>(std::min(lo, T(*y_hi + 1)));
    if (hi < T(*y_hi)) *y_hi = static_cast<int>(std::max(hi, T(*y_lo - 1)));
    return *y_lo <= *y_hi;
  }
  // Narrows the column range [*x_lo, *x_hi] of pixel row y; false when empty.
  bool Columns(const Splat<T>& s, int y, int* x_lo, int* x_hi) const {
    const T a = s.conic[0], b = s.conic[1], c = s.conic[2];
    if (!(a > T(0))) return *x_lo <= *x_hi;
    const T dy = s.v - (T(y) + T(0.5));
    const T disc = T(2) * a * threshold - dy * dy * (a * c - b * b);
    if (!(disc >= T(0))) return false;
    const T half = std::sqrt(disc) / a, centre = s.u + b * dy / a;
    const T lo = std::floor(centre - half - T(0.5)) - T(1);
    const T hi = std::ceil(centre + half - T(0.5)) + T(1);
    if (lo > T(*x_lo)) *x_lo = static_cast<int>(std::min(lo, T(*x_hi + 1)));
    if (hi < T(*x_hi)) *x_hi = static_cast<int>(std::max(hi, T(*x_lo - 1)));
    return *x_lo <= *x_hi;
  }
};

// Front-to-back compositing of one tile. T_buf/last are kTilePixels long,
// C_buf 3 * kTilePixels (planar). Writes transmittance, colour, walk length.
template <typename T>
void ForwardTileScalar(const Splat<T>* splats, const uint32_t* ids, int count, const TileRect& tile,
                       T* T_buf, T* C_buf, int32_t* last) {
  bool done[kTilePixels];
  int active = tile.w * tile.h;
  for (int p = 0; p < kTilePixels; ++p) {
    T_buf[p] = T(1);
    C_buf[p] = C_buf[kTilePixels + p] = C_buf[2 * kTilePixels + p] = T(0);
    last[p] = 0;
    done[p] = false;
  }
  for (int k = 0; k < count && active > 0; ++k) {
    const Splat<T>& s = splats[ids[k]];
    int ya = std::max(s.y0, tile.y0), yb = std::min(s.y1, tile.y0 + tile.h - 1);
    const AlphaSupport<T> support(s);
    if (!support.Visible() || !support.Rows(s, &ya, &yb)) continue;
    for (int y = ya; y <= yb; ++y) {
      int xa = std::max(s.x0, tile.x0), xb = std::min(s.x1, tile.x0 + tile.w - 1);
      if (!support.Columns(s, y, &xa, &xb)) continue;
      for (int x = xa; x <= xb; ++x) {
        const int p = (y - tile.y0) * kTileSize + (x - tile.x0);
        if (done[p]) continue;
        T dx, dy;
        const T power = Power(s, x, y, &dx, &dy);
        if (power > T(0)) continue;
        const T alpha = std::min(T(kMaxAlpha), s.opacity * std::exp(power));
        if (alpha < T(kMinAlpha)) continue;
        const T test_T = T_buf[p] * (T(1) - alpha);
        if (test_T < T(kMinTransmittance)) {
          done[p] = true;
          --active;
          continue;
        }
        const T w = alpha * T_buf[p];
        C_buf[p] += w * s.rgb[0];
        C_buf[kTilePixels + p] += w * s.rgb[1];
        C_buf[2 * kTilePixels + p] += w * s.rgb[2];
        T_buf[p] = test_T;
        last[p] = k + 1;
      }
    }
  }
}

// Number of values per splat in the splat-gradient arrays:
// du, dv, dQ00, dQ01, dQ11, d_opacity, d_rgb[3].
constexpr int kSplatGradSize = 9;

// Backward of ForwardTileScalar. final_T/last are the tile's forward outputs,
// g_C the planar colour gradient. Writes the gradient of tile entry k (the
// Gaussian ids[k]) to entry_grads[k * 9 + ...] for every k < count, so that
// the caller can sum them per Gaussian in a fixed order (bit-exact results
// for any thread count). Entries of fixed Gaussians (id < first_trainable) get
// zero gradients: nothing reads them.
template <typename T>
void BackwardTileScalar(const Splat<T>* splats, const uint32_t* ids, int count,
                        uint32_t first_trainable, const TileRect& tile, const T* final_T,
                        const int32_t* last, const T* g_C, const T* bg, T* entry_grads) {
  T T_cur[kTilePixels], S[3][kTilePixels], bg_term[kTilePixels];
  int max_last = 0;
  for (int p = 0; p < kTilePixels; ++p) {
    T_cur[p] = final_T[p];
    S[0][p] = S[1][p] = S[2][p] = T(0);
    bg_term[p] = final_T[p] *
                 (bg[0] * g_C[p] + bg[1] * g_C[kTilePixels + p] + bg[2] * g_C[2 * kTilePixels + p]);
    max_last = std::max(max_last, last[p]);
  }
  std::fill(entry_grads + static_cast<size_t>(max_last) * kSplatGradSize,
            entry_grads + static_cast<size_t>(count) * kSplatGradSize, T(0));
  for (int k = max_last - 1; k >= 0; --k) {
    const Splat<T>& s = splats[ids[k]];
    T acc[kSplatGradSize] = {};
    int ya = std::max(s.y0, tile.y0), yb = std::min(s.y1, tile.y0 + tile.h - 1);
    const AlphaSupport<T> support(s);
    const bool trainable = ids[k] >= first_trainable;
    if (!support.Visible() || !support.Rows(s, &ya, &yb)) ya = yb + 1;
    for (int y = ya; y <= yb; ++y) {
      int xa = std::max(s.x0, tile.x0), xb = std::min(s.x1, tile.x0 + tile.w - 1);
      if (!support.Columns(s, y, &xa, &xb)) continue;
      for (int x = xa; x <= xb; ++x) {
        const int p = (y - tile.y0) * kTileSize + (x - tile.x0);
        if (k >= last[p]) continue;
        T dx, dy;
        const T power = Power(s, x, y, &dx, &dy);
        if (power > T(0)) continue;
        const T G = std::exp(power);
        const T raw_alpha = s.opacity * G;
        const T alpha = std::min(T(kMaxAlpha), raw_alpha);
        if (alpha < T(kMinAlpha)) continue;
        const T one_minus = T(1) - alpha;
        T_cur[p] /= one_minus;
        const T w = alpha * T_cur[p];
        if (!trainable) {  // Fixed Gaussians only restore T and the colour behind them.
          for (int c = 0; c < 3; ++c) S[c][p] += w * s.rgb[c];
          continue;
        }
        const T gc0 = g_C[p], gc1 = g_C[kTilePixels + p], gc2 = g_C[2 * kTilePixels + p];
        acc[6] += w * gc0;
        acc[7] += w * gc1;
        acc[8] += w * gc2;
        const T inv = T(1) / one_minus;
        const T d_alpha = (s.rgb[0] * T_cur[p] - S[0][p] * inv) * gc0 +
                          (s.rgb[1] * T_cur[p] - S[1][p] * inv) * gc1 +
                          (s.rgb[2] * T_cur[p] - S[2][p] * inv) * gc2 - bg_term[p] * inv;
        S[0][p] += w * s.rgb[0];
        S[1][p] += w * s.rgb[1];
        S[2][p] += w * s.rgb[2];
        // The 0.99 clamp has zero derivative.
        if (raw_alpha >= T(kMaxAlpha)) continue;
        acc[5] += G * d_alpha;
        const T d_power = raw_alpha * d_alpha;
        acc[2] += T(-0.5) * dx * dx * d_power;
        acc[3] += -dx * dy * d_power;
        acc[4] += T(-0.5) * dy * dy * d_power;
        acc[0] += -(s.conic[0] * dx + s.conic[1] * dy) * d_power;
        acc[1] += -(s.conic[1] * dx + s.conic[2] * dy) * d_power;
      }
    }
    T* out = entry_grads + static_cast<size_t>(k) * kSplatGradSize;
    for (int j = 0; j < kSplatGradSize; ++j) out[j] = acc[j];
  }
}

// AVX2 versions for float (raster_avx2.cc); same contract as the scalar ones.
void ForwardTileAvx2(const Splat<float>* splats, const uint32_t* ids, int count,
                     const TileRect& tile, float* T_buf, float* C_buf, int32_t* last);
void BackwardTileAvx2(const Splat<float>* splats, const uint32_t* ids, int count,
                      uint32_t first_trainable, const TileRect& tile, const float* final_T,
                      const int32_t* last, const float* g_C, const float* bg, float* entry_grads);
bool Avx2Compiled();

}  // namespace densesfm::raster_internal
