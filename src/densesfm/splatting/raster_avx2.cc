// AVX2 + FMA raster kernels (forward and backward) (this file alone is compiled with -mavx2 -mfma;
// callers dispatch with __builtin_cpu_supports). A tile row of 16 pixels is
// two 8-lane halves; lanes outside the Gaussian's box or already finished are
// masked, which reproduces the scalar loop exactly up to exp() rounding.
#include "densesfm/splatting/raster_kernels.h"

#if defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>
#endif

namespace densesfm::raster_internal {

#if defined(__AVX2__) && defined(__FMA__)

bool Avx2Compiled() { return true; }

namespace {

constexpr int kPrefetchDistance = 4;  // Tile entries ahead.

// A 52-byte splat often straddles two cache lines.
inline void Prefetch(const Splat<float>* s) {
  __builtin_prefetch(s);
  __builtin_prefetch(reinterpret_cast<const char*>(s) + sizeof(Splat<float>) - 1);
}

// exp for x in [-30, 0] (Cephes polynomial, ~1 ulp); inputs are clamped.
inline __m256 Exp(__m256 x) {
  x = _mm256_max_ps(x, _mm256_set1_ps(-30.0f));
  const __m256 fx = _mm256_floor_ps(
      _mm256_fmadd_ps(x, _mm256_set1_ps(1.44269504088896341f), _mm256_set1_ps(0.5f)));
  x = _mm256_fnmadd_ps(fx, _mm256_set1_ps(0.693359375f), x);
  x = _mm256_fnmadd_ps(fx, _mm256_set1_ps(-2.12194440e-4f), x);
  __m256 y = _mm256_set1_ps(1.9875691500E-4f);
  y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(1.3981999507E-3f));
  y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(8.3334519073E-3f));
  y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(4.1665795894E-2f));
  y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(1.6666665459E-1f));
  y = _mm256_fmadd_ps(y, x, _mm256_set1_ps(5.0000001201E-1f));
  y = _mm256_fmadd_ps(y, _mm256_mul_ps(x, x), _mm256_add_ps(x, _mm256_set1_ps(1.0f)));
  const __m256i n =
      _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(fx), _mm256_set1_epi32(127)), 23);
  return _mm256_mul_ps(y, _mm256_castsi256_ps(n));
}

// Sum of the 8 lanes of v.
inline float SumLanes(__m256 v) {
  const __m128 quad = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  const __m128 pair = _mm_add_ps(quad, _mm_movehl_ps(quad, quad));
  return _mm_cvtss_f32(_mm_add_ss(pair, _mm_shuffle_ps(pair, pair, 1)));
}

// Lane j of the result is the sum of the 8 lanes of v[j] (j < 8).
inline __m256 SumLanes8(const __m256* v) {
  const __m256 s01 = _mm256_hadd_ps(v[0], v[1]), s23 = _mm256_hadd_ps(v[2], v[3]);
  const __m256 s45 = _mm256_hadd_ps(v[4], v[5]), s67 = _mm256_hadd_ps(v[6], v[7]);
  const __m256 s0123 = _mm256_hadd_ps(s01, s23), s4567 = _mm256_hadd_ps(s45, s67);
  // s0123 holds v0..v3's low-half sums in its low 128 bits and high-half sums
  // in its high 128 bits; likewise s4567 for v4..v7.
  return _mm256_add_ps(_mm256_permute2f128_ps(s0123, s4567, 0x20),
                       _mm256_permute2f128_ps(s0123, s4567, 0x31));
}

}  // namespace

void ForwardTileAvx2(const Splat<float>* splats, const uint32_t* ids, int count,
                     const TileRect& tile, float* T_buf, float* C_buf, int32_t* last) {
  alignas(32) int32_t done[kTilePixels];
  for (int p = 0; p < kTilePixels; ++p) {
    T_buf[p] = 1.0f;
    C_buf[p] = C_buf[kTilePixels + p] = C_buf[2 * kTilePixels + p] = 0.0f;
    last[p] = 0;
    // Lanes outside a partial tile count as finished.
    done[p] = ((p % kTileSize) < tile.w && (p / kTileSize) < tile.h) ? 0 : -1;
  }
  int active = tile.w * tile.h;
  const __m256 lane = _mm256_setr_ps(0.5f, 1.5f, 2.5f, 3.5f, 4.5f, 5.5f, 6.5f, 7.5f);
  const __m256i lane_i = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256 zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.0f);
  const __m256 max_alpha = _mm256_set1_ps(static_cast<float>(kMaxAlpha));
  const __m256 min_alpha = _mm256_set1_ps(static_cast<float>(kMinAlpha));
  const __m256 min_T = _mm256_set1_ps(static_cast<float>(kMinTransmittance));
  for (int k = 0; k < count && active > 0; ++k) {
    // Splats are visited in depth order, i.e. scattered in memory: without
    // the prefetch a fifth of the time goes to this load.
    if (k + kPrefetchDistance < count) Prefetch(splats + ids[k + kPrefetchDistance]);
    const Splat<float>& s = splats[ids[k]];
    int ya = std::max(s.y0, tile.y0), yb = std::min(s.y1, tile.y0 + tile.h - 1);
    const int box_xa = std::max(s.x0, tile.x0), box_xb = std::min(s.x1, tile.x0 + tile.w - 1);
    if (ya > yb || box_xa > box_xb) continue;
    const AlphaSupport<float> support(s);
    if (!support.Visible() || !support.Rows(s, &ya, &yb)) continue;
    // Per-row spans only pay when the box covers both 8-lane halves.
    const bool wide = (box_xa - tile.x0) / 8 != (box_xb - tile.x0) / 8;
    const __m256 u = _mm256_set1_ps(s.u), qa = _mm256_set1_ps(s.conic[0]);
    const __m256 qb = _mm256_set1_ps(s.conic[1]);
    const __m256 op = _mm256_set1_ps(s.opacity);
    const __m256 r = _mm256_set1_ps(s.rgb[0]), g = _mm256_set1_ps(s.rgb[1]),
                 b = _mm256_set1_ps(s.rgb[2]);
    const __m256i kk = _mm256_set1_epi32(k + 1);
    for (int y = ya; y <= yb; ++y) {
      int row_xa = box_xa, row_xb = box_xb;
      if (wide && !support.Columns(s, y, &row_xa, &row_xb)) continue;
      const int xa = row_xa - tile.x0, xb = row_xb - tile.x0;
      const int h0 = xa / 8, h1 = xb / 8;
      const float dyf = s.v - (static_cast<float>(y) + 0.5f);
      const __m256 dy = _mm256_set1_ps(dyf);
      const __m256 cdy2 = _mm256_set1_ps(-0.5f * s.conic[2] * dyf * dyf);
      const int row = (y - tile.y0) * kTileSize;
      for (int half = h0; half <= h1; ++half) {
        const int base = row + 8 * half;
        const __m256i xi = _mm256_add_epi32(lane_i, _mm256_set1_epi32(8 * half));
        // In box: xa <= x <= xb.
        const __m256i in_box =
            _mm256_andnot_si256(_mm256_or_si256(_mm256_cmpgt_epi32(_mm256_set1_epi32(xa), xi),
                                                _mm256_cmpgt_epi32(xi, _mm256_set1_epi32(xb))),
                                _mm256_set1_epi32(-1));
        const __m256i done_v = _mm256_load_si256(reinterpret_cast<const __m256i*>(done + base));
        __m256 mask = _mm256_castsi256_ps(_mm256_andnot_si256(done_v, in_box));
        if (_mm256_testz_ps(mask, mask)) continue;
        const __m256 px =
            _mm256_add_ps(_mm256_set1_ps(static_cast<float>(tile.x0 + 8 * half)), lane);
        const __m256 dx = _mm256_sub_ps(u, px);
        // power = -0.5 (a dx² + c dy²) - b dx dy
        __m256 power =
            _mm256_fmadd_ps(_mm256_mul_ps(_mm256_set1_ps(-0.5f), qa), _mm256_mul_ps(dx, dx), cdy2);
        power = _mm256_fnmadd_ps(_mm256_mul_ps(qb, dx), dy, power);
        mask = _mm256_and_ps(mask, _mm256_cmp_ps(power, zero, _CMP_LE_OQ));
        const __m256 alpha = _mm256_min_ps(max_alpha, _mm256_mul_ps(op, Exp(power)));
        mask = _mm256_and_ps(mask, _mm256_cmp_ps(alpha, min_alpha, _CMP_GE_OQ));
        const __m256 T = _mm256_loadu_ps(T_buf + base);
        const __m256 test_T = _mm256_mul_ps(T, _mm256_sub_ps(one, alpha));
        const __m256 stop = _mm256_and_ps(mask, _mm256_cmp_ps(test_T, min_T, _CMP_LT_OQ));
        const int stop_bits = _mm256_movemask_ps(stop);
        if (stop_bits != 0) {
          active -= __builtin_popcount(static_cast<unsigned>(stop_bits));
          _mm256_store_si256(reinterpret_cast<__m256i*>(done + base),
                             _mm256_or_si256(done_v, _mm256_castps_si256(stop)));
        }
        const __m256 comp = _mm256_andnot_ps(stop, mask);
        const __m256 w = _mm256_and_ps(comp, _mm256_mul_ps(alpha, T));
        _mm256_storeu_ps(C_buf + base, _mm256_fmadd_ps(w, r, _mm256_loadu_ps(C_buf + base)));
        float* cg = C_buf + kTilePixels + base;
        _mm256_storeu_ps(cg, _mm256_fmadd_ps(w, g, _mm256_loadu_ps(cg)));
        float* cb = C_buf + 2 * kTilePixels + base;
        _mm256_storeu_ps(cb, _mm256_fmadd_ps(w, b, _mm256_loadu_ps(cb)));
        _mm256_storeu_ps(T_buf + base, _mm256_blendv_ps(T, test_T, comp));
        const __m256i old_last = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(last + base));
        _mm256_storeu_si256(reinterpret_cast<__m256i*>(last + base),
                            _mm256_castps_si256(_mm256_blendv_ps(_mm256_castsi256_ps(old_last),
                                                                 _mm256_castsi256_ps(kk), comp)));
      }
    }
  }
}

namespace {

// Per-pixel state of the backward walk: the transmittance, restored from the
// final one splat by splat; the colour accumulated behind the current splat
// (S); the background's share of the gradient; the deepest splat any pixel
// composited.
struct BackwardTileState {
  alignas(32) float T_cur[kTilePixels];
  alignas(32) float S[3][kTilePixels];
  alignas(32) float bg_term[kTilePixels];
  int max_last = 0;

  BackwardTileState(const float* final_T, const int32_t* last, const float* g_C, const float* bg) {
    for (int p = 0; p < kTilePixels; ++p) {
      T_cur[p] = final_T[p];
      S[0][p] = S[1][p] = S[2][p] = 0.0f;
      bg_term[p] = final_T[p] * (bg[0] * g_C[p] + bg[1] * g_C[kTilePixels + p] +
                                 bg[2] * g_C[2 * kTilePixels + p]);
      max_last = std::max(max_last, last[p]);
    }
  }
};

}  // namespace

void BackwardTileAvx2(const Splat<float>* splats, const uint32_t* ids, int count,
                      uint32_t first_trainable, const TileRect& tile, const float* final_T,
                      const int32_t* last, const float* g_C, const float* bg, float* entry_grads) {
  BackwardTileState state(final_T, last, g_C, bg);
  float* T_cur = state.T_cur;
  float(*S)[kTilePixels] = state.S;
  const float* bg_term = state.bg_term;
  const int max_last = state.max_last;
  std::fill(entry_grads + static_cast<size_t>(max_last) * kSplatGradSize,
            entry_grads + static_cast<size_t>(count) * kSplatGradSize, 0.0f);
  const __m256 lane = _mm256_setr_ps(0.5f, 1.5f, 2.5f, 3.5f, 4.5f, 5.5f, 6.5f, 7.5f);
  const __m256i lane_i = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256 zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.0f);
  const __m256 half_neg = _mm256_set1_ps(-0.5f);
  const __m256 max_alpha = _mm256_set1_ps(static_cast<float>(kMaxAlpha));
  const __m256 min_alpha = _mm256_set1_ps(static_cast<float>(kMinAlpha));
  for (int k = max_last - 1; k >= 0; --k) {
    if (k >= kPrefetchDistance) Prefetch(splats + ids[k - kPrefetchDistance]);
    const Splat<float>& s = splats[ids[k]];
    __m256 acc[kSplatGradSize];
    for (__m256& a : acc) a = zero;
    int ya = std::max(s.y0, tile.y0), yb = std::min(s.y1, tile.y0 + tile.h - 1);
    const int box_xa = std::max(s.x0, tile.x0), box_xb = std::min(s.x1, tile.x0 + tile.w - 1);
    const AlphaSupport<float> support(s);
    const bool trainable = ids[k] >= first_trainable;
    if (ya <= yb && box_xa <= box_xb && support.Visible() && support.Rows(s, &ya, &yb)) {
      const bool wide = (box_xa - tile.x0) / 8 != (box_xb - tile.x0) / 8;
      const __m256 u = _mm256_set1_ps(s.u), qa = _mm256_set1_ps(s.conic[0]);
      const __m256 qb = _mm256_set1_ps(s.conic[1]), qc = _mm256_set1_ps(s.conic[2]);
      const __m256 op = _mm256_set1_ps(s.opacity);
      const __m256 r = _mm256_set1_ps(s.rgb[0]), g = _mm256_set1_ps(s.rgb[1]),
                   b = _mm256_set1_ps(s.rgb[2]);
      const __m256i kk = _mm256_set1_epi32(k);
      for (int y = ya; y <= yb; ++y) {
        int row_xa = box_xa, row_xb = box_xb;
        if (wide && !support.Columns(s, y, &row_xa, &row_xb)) continue;
        const int xa = row_xa - tile.x0, xb = row_xb - tile.x0;
        const __m256i xa_v = _mm256_set1_epi32(xa), xb_v = _mm256_set1_epi32(xb);
        const int h0 = xa / 8, h1 = xb / 8;
        // Same arithmetic as ForwardTileAvx2, so alpha (and T) match it exactly.
        const float dyf = s.v - (static_cast<float>(y) + 0.5f);
        const __m256 dy = _mm256_set1_ps(dyf);
        const __m256 cdy2 = _mm256_set1_ps(-0.5f * s.conic[2] * dyf * dyf);
        const int row = (y - tile.y0) * kTileSize;
        for (int half = h0; half <= h1; ++half) {
          const int base = row + 8 * half;
          const __m256i xi = _mm256_add_epi32(lane_i, _mm256_set1_epi32(8 * half));
          const __m256i out_box =
              _mm256_or_si256(_mm256_cmpgt_epi32(xa_v, xi), _mm256_cmpgt_epi32(xi, xb_v));
          const __m256i walked = _mm256_cmpgt_epi32(
              _mm256_load_si256(reinterpret_cast<const __m256i*>(last + base)), kk);
          __m256 mask = _mm256_castsi256_ps(_mm256_andnot_si256(out_box, walked));
          if (_mm256_testz_ps(mask, mask)) continue;
          const __m256 px =
              _mm256_add_ps(_mm256_set1_ps(static_cast<float>(tile.x0 + 8 * half)), lane);
          const __m256 dx = _mm256_sub_ps(u, px);
          __m256 power = _mm256_fmadd_ps(_mm256_mul_ps(half_neg, qa), _mm256_mul_ps(dx, dx), cdy2);
          power = _mm256_fnmadd_ps(_mm256_mul_ps(qb, dx), dy, power);
          mask = _mm256_and_ps(mask, _mm256_cmp_ps(power, zero, _CMP_LE_OQ));
          // min(power, 0) keeps masked lanes finite (no inf * 0 below).
          const __m256 G = Exp(_mm256_min_ps(power, zero));
          const __m256 raw = _mm256_mul_ps(op, G);
          const __m256 alpha = _mm256_min_ps(max_alpha, raw);
          mask = _mm256_and_ps(mask, _mm256_cmp_ps(alpha, min_alpha, _CMP_GE_OQ));
          const __m256 one_minus = _mm256_sub_ps(one, alpha);
          const __m256 inv = _mm256_div_ps(one, one_minus);
          const __m256 T_old = _mm256_load_ps(T_cur + base);
          const __m256 T_new = _mm256_mul_ps(T_old, inv);
          _mm256_store_ps(T_cur + base, _mm256_blendv_ps(T_old, T_new, mask));
          const __m256 w = _mm256_and_ps(mask, _mm256_mul_ps(alpha, T_new));
          if (!trainable) {
            // Fixed Gaussians only restore T and the colour behind them.
            _mm256_store_ps(S[0] + base, _mm256_fmadd_ps(w, r, _mm256_load_ps(S[0] + base)));
            _mm256_store_ps(S[1] + base, _mm256_fmadd_ps(w, g, _mm256_load_ps(S[1] + base)));
            _mm256_store_ps(S[2] + base, _mm256_fmadd_ps(w, b, _mm256_load_ps(S[2] + base)));
            continue;
          }
          const __m256 gc0 = _mm256_load_ps(g_C + base);
          const __m256 gc1 = _mm256_load_ps(g_C + kTilePixels + base);
          const __m256 gc2 = _mm256_load_ps(g_C + 2 * kTilePixels + base);
          acc[6] = _mm256_fmadd_ps(w, gc0, acc[6]);
          acc[7] = _mm256_fmadd_ps(w, gc1, acc[7]);
          acc[8] = _mm256_fmadd_ps(w, gc2, acc[8]);
          const __m256 s0 = _mm256_load_ps(S[0] + base), s1 = _mm256_load_ps(S[1] + base);
          const __m256 s2 = _mm256_load_ps(S[2] + base);
          __m256 d_alpha = _mm256_mul_ps(_mm256_fmsub_ps(r, T_new, _mm256_mul_ps(s0, inv)), gc0);
          d_alpha =
              _mm256_fmadd_ps(_mm256_fmsub_ps(g, T_new, _mm256_mul_ps(s1, inv)), gc1, d_alpha);
          d_alpha =
              _mm256_fmadd_ps(_mm256_fmsub_ps(b, T_new, _mm256_mul_ps(s2, inv)), gc2, d_alpha);
          d_alpha = _mm256_fnmadd_ps(_mm256_load_ps(bg_term + base), inv, d_alpha);
          _mm256_store_ps(S[0] + base, _mm256_fmadd_ps(w, r, s0));
          _mm256_store_ps(S[1] + base, _mm256_fmadd_ps(w, g, s1));
          _mm256_store_ps(S[2] + base, _mm256_fmadd_ps(w, b, s2));
          // The 0.99 clamp has zero derivative.
          const __m256 gmask = _mm256_and_ps(mask, _mm256_cmp_ps(raw, max_alpha, _CMP_LT_OQ));
          d_alpha = _mm256_and_ps(gmask, d_alpha);
          acc[5] = _mm256_fmadd_ps(G, d_alpha, acc[5]);
          const __m256 dp = _mm256_mul_ps(raw, d_alpha);
          const __m256 hdp = _mm256_mul_ps(half_neg, dp);
          acc[2] = _mm256_fmadd_ps(_mm256_mul_ps(dx, dx), hdp, acc[2]);
          acc[3] = _mm256_fnmadd_ps(_mm256_mul_ps(dx, dy), dp, acc[3]);
          acc[4] = _mm256_fmadd_ps(_mm256_mul_ps(dy, dy), hdp, acc[4]);
          acc[0] = _mm256_fnmadd_ps(_mm256_fmadd_ps(qa, dx, _mm256_mul_ps(qb, dy)), dp, acc[0]);
          acc[1] = _mm256_fnmadd_ps(_mm256_fmadd_ps(qb, dx, _mm256_mul_ps(qc, dy)), dp, acc[1]);
        }
      }
    }
    float* out = entry_grads + static_cast<size_t>(k) * kSplatGradSize;
    if (!trainable) {  // Nothing reads fixed Gaussians' entries.
      std::fill(out, out + kSplatGradSize, 0.0f);
      continue;
    }
    // Lane sums of acc[0..7] at once (a fixed order, so results do not depend
    // on the schedule), then acc[8].
    _mm256_storeu_ps(out, SumLanes8(acc));
    out[8] = SumLanes(acc[8]);
  }
}

#else

bool Avx2Compiled() { return false; }

void ForwardTileAvx2(const Splat<float>* splats, const uint32_t* ids, int count,
                     const TileRect& tile, float* T_buf, float* C_buf, int32_t* last) {
  ForwardTileScalar(splats, ids, count, tile, T_buf, C_buf, last);
}

void BackwardTileAvx2(const Splat<float>* splats, const uint32_t* ids, int count,
                      uint32_t first_trainable, const TileRect& tile, const float* final_T,
                      const int32_t* last, const float* g_C, const float* bg, float* entry_grads) {
  BackwardTileScalar(splats, ids, count, first_trainable, tile, final_T, last, g_C, bg,
                     entry_grads);
}

#endif

}  // namespace densesfm::raster_internal
