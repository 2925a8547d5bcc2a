#include "densesfm/matching/epipm.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Dense>
#include <fmt/format.h>
#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define DENSESFM_EPIPM_X86 1
#endif
#include <opencv2/imgproc.hpp>
#include <opencv2/ximgproc.hpp>
#include <spdlog/spdlog.h>

#include "densesfm/util/cpu_features.h"
#include "densesfm/util/threads.h"

namespace densesfm {
namespace {

constexpr int kHalfWindow = 3;   // 7x7 ZNCC window.
constexpr int kMinSamples = 25;  // At least half the window must land inside B.
constexpr int kWindowArea = (2 * kHalfWindow + 1) * (2 * kHalfWindow + 1);
constexpr float kInvalidCost = 3.f;
constexpr int kNumLevels = 3;
// Off-epipolar search (RefineOffEpipolar): +-1.5 level-0 px in 0.5 px steps, and
// the least cost gain that moves a match (below it the cost is flat across the line).
constexpr float kOffEpipolarPx = 1.5f;
constexpr float kOffEpipolarStepPx = 0.5f;
constexpr float kOffEpipolarMinGain = 0.005f;
constexpr float kHomographyResidualPx = 6.f;  // Residual search around H, dense px.
const float kNaN = std::numeric_limits<float>::quiet_NaN();

struct V3 {
  float x, y, z;
};

// Per-pixel hypothesis: parallax rho = w.p at the pixel centre, slant (w1, w2)
// per pixel of window offset, and tau, the second residual direction used
// only in homography mode.
struct State {
  float rho = 0, w1 = 0, w2 = 0, tau = 0;
};

// The geometry of one direction at one pyramid level (level pixels, COLMAP).
struct LevelGeometry {
  float h[9];  // H0, row-major.
  V3 e, f;     // Parallax direction e' and (homography mode) second direction.
};

struct Model {
  Eigen::Matrix3d H0;
  Eigen::Vector3d e, f;
  bool homography_mode = false;
  float rho_lo = 0, rho_hi = 0, tau_lo = 0, tau_hi = 0;
};

LevelGeometry ModelAtLevel(const Model& model, int level) {
  const double s = std::ldexp(1.0, -level);
  const Eigen::DiagonalMatrix<double, 3> S(s, s, 1.0);
  const Eigen::Matrix3d H = S * model.H0 * S.inverse();
  const Eigen::Vector3d e = S * model.e, f = S * model.f;
  LevelGeometry g;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) g.h[3 * r + c] = static_cast<float>(H(r, c));
  }
  g.e = {static_cast<float>(e.x()), static_cast<float>(e.y()), static_cast<float>(e.z())};
  g.f = {static_cast<float>(f.x()), static_cast<float>(f.y()), static_cast<float>(f.z())};
  return g;
}

// 1 - ZNCC from the window sums.
inline float CostFromSums(float sa, float saa, float sb, float sbb, float sab, int n) {
  if (n < kMinSamples) return kInvalidCost;
  const float inv_n = 1.f / n;
  const float va = saa - sa * sa * inv_n;
  const float vb = sbb - sb * sb * inv_n;
  if (va <= 1e-7f * n || vb <= 1e-7f * n) return 1.f;  // Flat: no evidence either way.
  const float zncc = (sab - sa * sb * inv_n) / std::sqrt(va * vb);
  return 1.f - zncc;
}

inline uint32_t Hash(uint32_t a, uint32_t b, uint32_t c) {
  uint32_t h = a * 0x9E3779B1u ^ (b + 0x7F4A7C15u) * 0x85EBCA77u ^ (c + 0x165667B1u) * 0xC2B2AE3Du;
  h ^= h >> 15;
  h *= 0x2C1B3C6Du;
  h ^= h >> 12;
  h *= 0x297A2D39u;
  h ^= h >> 15;
  return h;
}
// Uniform in [-1, 1), deterministic per pixel so results do not depend on threads.
inline float Uniform(uint32_t a, uint32_t b, uint32_t c) {
  return static_cast<float>(Hash(a, b, c) >> 8) * (2.f / 16777216.f) - 1.f;
}

// Sums over the valid samples of one slanted 7x7 window (see
// DirectionSolver::Cost for the geometry).
struct WindowSums {
  float sa, saa, sb, sbb, sab;
  int n;
};

// Window point q = p + (dx, dy) maps to n(q) = c0 + dx * cx + dy * cy.
struct WindowMap {
  float c0x, c0y, c0z, cxx, cxy, cxz, cyx, cyy, cyz;
};

#ifdef DENSESFM_EPIPM_X86
// Four (B(v, u), B(v, u + 1)) pairs at row + i_k, as 8 floats.
__attribute__((target("avx2,fma"))) inline __m256 LoadPairs(const float* row, const int* i) {
  // _mm_loadl_epi64 reads through a may_alias type, so this is no aliasing violation.
  const auto load = [row](int k) __attribute__((target("avx2,fma"))) {
    return _mm_loadl_epi64(reinterpret_cast<const __m128i*>(row + k));
  };
  const __m128i p01 = _mm_unpacklo_epi64(load(i[0]), load(i[1]));
  const __m128i p23 = _mm_unpacklo_epi64(load(i[2]), load(i[3]));
  return _mm256_castsi256_ps(_mm256_inserti128_si256(_mm256_castsi128_si256(p01), p23, 1));
}

// One row of the window per 8-lane vector (lane 7 masked off): the 49
// divisions and bilinear lookups are the hot spot of the whole stage. a points
// at A(y, x); b is B's first row. Equal to the scalar path up to float
// rounding (summation order). Bilinear taps are loaded as adjacent pairs with
// plain loads: on the machines measured AVX2 gathers were 2x slower than that.
__attribute__((target("avx2,fma"))) WindowSums SumWindowAvx2(const float* a, size_t a_step,
                                                             const float* b, size_t b_step,
                                                             float max_u, float max_v,
                                                             const WindowMap& m) {
  const __m256 lane = _mm256_setr_ps(-3, -2, -1, 0, 1, 2, 3, 4);
  const __m256i row_mask = _mm256_setr_epi32(-1, -1, -1, -1, -1, -1, -1, 0);
  const __m256 cxx = _mm256_set1_ps(m.cxx), cxy = _mm256_set1_ps(m.cxy);
  const __m256 cxz = _mm256_set1_ps(m.cxz);
  const __m256 half = _mm256_set1_ps(0.5f), zero = _mm256_setzero_ps(), one = _mm256_set1_ps(1.f);
  const __m256 min_z = _mm256_set1_ps(1e-6f);
  const __m256 vmax_u = _mm256_set1_ps(max_u), vmax_v = _mm256_set1_ps(max_v);
  const __m256i vstep = _mm256_set1_epi32(static_cast<int>(b_step));
  // Lane order that makes the pair de-interleave below come out in natural order.
  const __m256i pair_order = _mm256_setr_epi32(0, 1, 4, 5, 2, 3, 6, 7);
  alignas(32) int offsets[8];
  __m256 sa = zero, saa = zero, sb = zero, sbb = zero, sab = zero;
  int n = 0;
  for (int dy = -kHalfWindow; dy <= kHalfWindow; ++dy) {
    const __m256 nx = _mm256_fmadd_ps(lane, cxx, _mm256_set1_ps(m.c0x + dy * m.cyx));
    const __m256 ny = _mm256_fmadd_ps(lane, cxy, _mm256_set1_ps(m.c0y + dy * m.cyy));
    const __m256 nz = _mm256_fmadd_ps(lane, cxz, _mm256_set1_ps(m.c0z + dy * m.cyz));
    __m256 valid =
        _mm256_and_ps(_mm256_castsi256_ps(row_mask), _mm256_cmp_ps(nz, min_z, _CMP_GT_OQ));
    // Invalid lanes divide by 1 so nothing below sees inf or NaN.
    const __m256 inv = _mm256_div_ps(one, _mm256_blendv_ps(one, nz, valid));
    __m256 u = _mm256_fmsub_ps(nx, inv, half), v = _mm256_fmsub_ps(ny, inv, half);
    valid = _mm256_and_ps(valid, _mm256_cmp_ps(u, zero, _CMP_GE_OQ));
    valid = _mm256_and_ps(valid, _mm256_cmp_ps(v, zero, _CMP_GE_OQ));
    valid = _mm256_and_ps(valid, _mm256_cmp_ps(u, vmax_u, _CMP_LT_OQ));
    valid = _mm256_and_ps(valid, _mm256_cmp_ps(v, vmax_v, _CMP_LT_OQ));
    const int bits = _mm256_movemask_ps(valid);
    if (bits == 0) continue;
    n += __builtin_popcount(static_cast<unsigned>(bits));
    // Invalid lanes read B(0, 0): in bounds, masked out below.
    u = _mm256_and_ps(u, valid);
    v = _mm256_and_ps(v, valid);
    const __m256i iu = _mm256_cvttps_epi32(u), iv = _mm256_cvttps_epi32(v);
    const __m256 fu = _mm256_sub_ps(u, _mm256_cvtepi32_ps(iu));
    const __m256 fv = _mm256_sub_ps(v, _mm256_cvtepi32_ps(iv));
    const __m256i idx = _mm256_add_epi32(_mm256_mullo_epi32(iv, vstep), iu);
    _mm256_store_si256(reinterpret_cast<__m256i*>(offsets),
                       _mm256_permutevar8x32_epi32(idx, pair_order));
    const __m256 t_lo = LoadPairs(b, offsets), t_hi = LoadPairs(b, offsets + 4);
    const float* b_next = b + b_step;
    const __m256 d_lo = LoadPairs(b_next, offsets), d_hi = LoadPairs(b_next, offsets + 4);
    const __m256 b00 = _mm256_shuffle_ps(t_lo, t_hi, _MM_SHUFFLE(2, 0, 2, 0));
    const __m256 b01 = _mm256_shuffle_ps(t_lo, t_hi, _MM_SHUFFLE(3, 1, 3, 1));
    const __m256 b10 = _mm256_shuffle_ps(d_lo, d_hi, _MM_SHUFFLE(2, 0, 2, 0));
    const __m256 b11 = _mm256_shuffle_ps(d_lo, d_hi, _MM_SHUFFLE(3, 1, 3, 1));
    const __m256 top = _mm256_fmadd_ps(fu, _mm256_sub_ps(b01, b00), b00);
    const __m256 bottom = _mm256_fmadd_ps(fu, _mm256_sub_ps(b11, b10), b10);
    const __m256 bv = _mm256_and_ps(_mm256_fmadd_ps(fv, _mm256_sub_ps(bottom, top), top), valid);
    const float* a_row = a + static_cast<std::ptrdiff_t>(dy) * static_cast<std::ptrdiff_t>(a_step);
    const __m256 av = _mm256_and_ps(_mm256_maskload_ps(a_row - kHalfWindow, row_mask), valid);
    sa = _mm256_add_ps(sa, av);
    saa = _mm256_fmadd_ps(av, av, saa);
    sb = _mm256_add_ps(sb, bv);
    sbb = _mm256_fmadd_ps(bv, bv, sbb);
    sab = _mm256_fmadd_ps(av, bv, sab);
  }
  const auto hsum = [](__m256 x) __attribute__((target("avx2,fma"))) {
    const __m128 s4 = _mm_add_ps(_mm256_castps256_ps128(x), _mm256_extractf128_ps(x, 1));
    const __m128 s2 = _mm_add_ps(s4, _mm_movehl_ps(s4, s4));
    return _mm_cvtss_f32(_mm_add_ss(s2, _mm_movehdup_ps(s2)));
  };
  return {hsum(sa), hsum(saa), hsum(sb), hsum(sbb), hsum(sab), n};
}

constexpr bool kAvx2KernelCompiled = true;
#else
constexpr bool kAvx2KernelCompiled = false;
#endif

class DirectionSolver {
 public:
  DirectionSolver(const std::vector<cv::Mat>& pyr_a, const std::vector<cv::Mat>& pyr_b,
                  const Model& model, int threads, uint32_t seed, bool simd)
      : pyr_a_(pyr_a), pyr_b_(pyr_b), model_(model), threads_(threads), seed_(seed), simd_(simd) {}

  // Runs the coarse-to-fine optimisation; leaves the level-0 states and costs.
  void Solve(const std::vector<Eigen::Vector2d>& inliers_a,
             const std::vector<Eigen::Vector2d>& inliers_b);
  // Warp (level-0 B px, COLMAP; NaN where invalid), ZNCC and the warp's
  // Jacobian d x_B / d x_A under each pixel's plane (CV_32FC4, row-major 2x2).
  void Outputs(cv::Mat* warp, cv::Mat* zncc, cv::Mat* jacobian) const;
  // Distinctiveness where gate (CV_8U) is set, 0 elsewhere: it costs 14-28
  // ZNCC evaluations per cell, so only cells that can still be kept pay.
  cv::Mat Distinctiveness(const cv::Mat& gate) const;
  // F mode: moves the match of every gated cell across its epipolar line (at
  // most kOffEpipolarPx) to the best ZNCC, updating warp and zncc. The search
  // above keeps matches on the lines of the SIFT F, whose error away from the
  // SIFT inliers reaches several pixels on weak pairs; every dense match of the
  // pair would carry that error into the bundle adjustment.
  void RefineOffEpipolar(const cv::Mat& gate, cv::Mat* warp, cv::Mat* zncc) const;

 private:
  // shift_x, shift_y: a constant offset of the whole window in B (level px).
  float Cost(int level, int x, int y, const State& s, float shift_x = 0.f,
             float shift_y = 0.f) const;
  // |d x_B / d rho| and |d x_B / d tau| in level pixels at the window centre.
  void Jacobians(int level, int x, int y, const State& s, float* j_rho, float* j_tau) const;
  // d x_B / d p for a state direction d (g.e: rho, g.f: tau) at the window
  // centre, in level pixels.
  cv::Vec2f ImageDerivative(int level, int x, int y, const State& s, const V3& d) const;
  // Runs body(x, y, idx) on every cell with gate set, rows across the threads.
  template <typename Body>
  void ForEachGatedCell(const cv::Mat& gate, Body&& body) const;
  void InitCoarsest(int level, const std::vector<Eigen::Vector2d>& inliers_a,
                    const std::vector<Eigen::Vector2d>& inliers_b);
  void Upsample(int from_level);
  // PatchMatch at one level: per iteration, a red and a black pass over the
  // pixels, each trying its neighbours' planes and random perturbations.
  void Iterate(int level, int iterations, float radius0, float slope0);
  // What one pass of Iterate tries.
  struct Pass {
    int level = 0, iteration = 0;
    int stamp = 0;  // 2 * iteration + colour (see changed_).
    int num_offsets = 8, num_random = 3;
    float radius = 0.f, slope = 0.f;  // Of the random perturbations, in level px.
    uint32_t salt = 0;
    float rho_tol = 0.f;  // Neighbour planes this close to the current one are skipped.
  };
  struct Candidate {
    State state;
    float cost;
  };
  Pass MakePass(int level, int it, int colour, float radius0, float slope0) const;
  void UpdatePixel(const Pass& pass, int x, int y);
  // Clamps the candidate; true (and *best replaced) when it costs less.
  bool TryCandidate(int level, int x, int y, State candidate, Candidate* best) const;
  bool PropagateNeighbours(const Pass& pass, int x, int y, int last_evaluated,
                           Candidate* best) const;
  bool TryRandomPerturbations(const Pass& pass, int x, int y, size_t idx, Candidate* best) const;
  float RhoFromTarget(const LevelGeometry& g, float px, float py, float tx, float ty,
                      float* tau) const;
  void Clamp(State* s) const;
  bool Inside(int level, int x, int y) const {
    const cv::Mat& a = pyr_a_[level];
    return x >= kHalfWindow && y >= kHalfWindow && x < a.cols - kHalfWindow &&
           y < a.rows - kHalfWindow;
  }

  const std::vector<cv::Mat>& pyr_a_;
  const std::vector<cv::Mat>& pyr_b_;
  Model model_;
  std::array<LevelGeometry, kNumLevels> geometry_{};
  int threads_;
  uint32_t seed_;
  bool simd_;  // AVX2/FMA cost kernel (checked by the caller).
  int width_ = 0, height_ = 0;
  std::vector<State> states_;
  std::vector<float> costs_;
  // Pass stamps (2 * iteration + colour) of the last state change and the
  // last evaluation of every pixel. A neighbour whose state has not changed
  // since a pixel last tried it cannot win now (costs only decrease), so the
  // skip is exact and saves most propagation work after the first pass.
  std::vector<int> changed_, evaluated_;
  // Per level: sum and sum of squares of A over each pixel's window.
  std::array<std::vector<float>, kNumLevels> window_sum_, window_sum_sq_;
};

float DirectionSolver::Cost(int level, int x, int y, const State& s, float shift_x,
                            float shift_y) const {
  const LevelGeometry& g = geometry_[level];
  const cv::Mat& A = pyr_a_[level];
  const cv::Mat& B = pyr_b_[level];
  const float px = x + 0.5f, py = y + 0.5f;
  const float* h = g.h;
  // Window point q = p + (dx, dy): n(q) = c0 + dx * cx + dy * cy (linear in q).
  float c0x = h[0] * px + h[1] * py + h[2] + s.rho * g.e.x + s.tau * g.f.x;
  float c0y = h[3] * px + h[4] * py + h[5] + s.rho * g.e.y + s.tau * g.f.y;
  const float c0z = h[6] * px + h[7] * py + h[8] + s.rho * g.e.z + s.tau * g.f.z;
  float cxx = h[0] + s.w1 * g.e.x, cxy = h[3] + s.w1 * g.e.y;
  const float cxz = h[6] + s.w1 * g.e.z;
  float cyx = h[1] + s.w2 * g.e.x, cyy = h[4] + s.w2 * g.e.y;
  const float cyz = h[7] + s.w2 * g.e.z;
  if (shift_x != 0.f || shift_y != 0.f) {
    // u = n_x / n_z, so adding shift * n_z to n_x moves every window point by shift.
    c0x += shift_x * c0z;
    c0y += shift_y * c0z;
    cxx += shift_x * cxz;
    cxy += shift_y * cxz;
    cyx += shift_x * cyz;
    cyy += shift_y * cyz;
  }
  const float max_u = static_cast<float>(B.cols - 1), max_v = static_cast<float>(B.rows - 1);
  const size_t step = B.step1();
  const float* bdata = B.ptr<float>(0);
  float sa = 0, saa = 0, sb = 0, sbb = 0, sab = 0;
  int n = 0;
#ifdef DENSESFM_EPIPM_X86
  if (simd_) {
    const WindowSums w = SumWindowAvx2(A.ptr<float>(y) + x, A.step1(), bdata, step, max_u, max_v,
                                       {c0x, c0y, c0z, cxx, cxy, cxz, cyx, cyy, cyz});
    return CostFromSums(w.sa, w.saa, w.sb, w.sbb, w.sab, w.n);
  }
#endif
  // kWithA: also sum A over the valid samples. Usually all 49 are valid and
  // the precomputed window sums (same order, so bitwise the same) are used.
  const auto accumulate = [&]<bool kWithA>() {
    for (int dy = -kHalfWindow; dy <= kHalfWindow; ++dy) {
      const float* arow = A.ptr<float>(y + dy) + x;
      float nx = c0x + dy * cyx - kHalfWindow * cxx;
      float ny = c0y + dy * cyy - kHalfWindow * cxy;
      float nz = c0z + dy * cyz - kHalfWindow * cxz;
      for (int dx = -kHalfWindow; dx <= kHalfWindow; ++dx, nx += cxx, ny += cxy, nz += cxz) {
        if (nz <= 1e-6f) continue;  // Behind camera B (cheirality sign is normalised to +).
        const float inv = 1.f / nz;
        const float u = nx * inv - 0.5f, v = ny * inv - 0.5f;
        if (!(u >= 0.f && v >= 0.f && u < max_u && v < max_v)) continue;
        const float av = arow[dx];
        if constexpr (kWithA) {
          sa += av;
          saa += av * av;
          continue;
        }
        const int iu = static_cast<int>(u), iv = static_cast<int>(v);
        const float fu = u - iu, fv = v - iv;
        const float* b0 = bdata + iv * step + iu;
        const float* b1 = b0 + step;
        const float top = b0[0] + fu * (b0[1] - b0[0]);
        const float bottom = b1[0] + fu * (b1[1] - b1[0]);
        const float bv = top + fv * (bottom - top);
        sb += bv;
        sbb += bv * bv;
        sab += av * bv;
        ++n;
      }
    }
  };
  accumulate.template operator()<false>();
  if (n == kWindowArea) {
    const size_t idx = static_cast<size_t>(y) * A.cols + x;
    sa = window_sum_[level][idx];
    saa = window_sum_sq_[level][idx];
  } else if (n >= kMinSamples) {
    accumulate.template operator()<true>();
  }
  return CostFromSums(sa, saa, sb, sbb, sab, n);
}

cv::Vec2f DirectionSolver::ImageDerivative(int level, int x, int y, const State& s,
                                           const V3& d) const {
  const LevelGeometry& g = geometry_[level];
  const float* h = g.h;
  const float px = x + 0.5f, py = y + 0.5f;
  const float nx = h[0] * px + h[1] * py + h[2] + s.rho * g.e.x + s.tau * g.f.x;
  const float ny = h[3] * px + h[4] * py + h[5] + s.rho * g.e.y + s.tau * g.f.y;
  const float nz = h[6] * px + h[7] * py + h[8] + s.rho * g.e.z + s.tau * g.f.z;
  const float inv2 = 1.f / std::max(nz * nz, 1e-12f);
  return {(d.x * nz - nx * d.z) * inv2, (d.y * nz - ny * d.z) * inv2};
}

void DirectionSolver::Jacobians(int level, int x, int y, const State& s, float* j_rho,
                                float* j_tau) const {
  const auto norm = [&](const V3& d) {
    const cv::Vec2f v = ImageDerivative(level, x, y, s, d);
    return std::max(std::sqrt(v[0] * v[0] + v[1] * v[1]), 1e-6f);
  };
  *j_rho = norm(geometry_[level].e);
  *j_tau = model_.homography_mode ? norm(geometry_[level].f) : 1.f;
}

template <typename Body>
void DirectionSolver::ForEachGatedCell(const cv::Mat& gate, Body&& body) const {
#pragma omp parallel for num_threads(threads_) schedule(dynamic, 4)
  for (int y = 0; y < height_; ++y) {
    const uchar* gate_row = gate.ptr<uchar>(y);
    for (int x = 0; x < width_; ++x) {
      if (gate_row[x]) body(x, y, static_cast<size_t>(y) * width_ + x);
    }
  }
}

float DirectionSolver::RhoFromTarget(const LevelGeometry& g, float px, float py, float tx, float ty,
                                     float* tau) const {
  const float* h = g.h;
  const Eigen::Vector3f hp(h[0] * px + h[1] * py + h[2], h[3] * px + h[4] * py + h[5],
                           h[6] * px + h[7] * py + h[8]);
  if (model_.homography_mode) {
    // e' = (k,0,0), f' = (0,k,0): x' * hz = hx + rho k, y' * hz = hy + tau k.
    *tau = (ty * hp.z() - hp.y()) / g.f.y;
    return (tx * hp.z() - hp.x()) / g.e.x;
  }
  *tau = 0;
  const Eigen::Vector3f t(tx, ty, 1.f), e(g.e.x, g.e.y, g.e.z);
  const Eigen::Vector3f u = t.cross(e), v = t.cross(hp);
  const float uu = u.squaredNorm();
  return uu > 0 ? -u.dot(v) / uu : 0.f;
}

void DirectionSolver::Clamp(State* s) const {
  s->rho = std::clamp(s->rho, model_.rho_lo, model_.rho_hi);
  s->tau = std::clamp(s->tau, model_.tau_lo, model_.tau_hi);
}

void DirectionSolver::InitCoarsest(int level, const std::vector<Eigen::Vector2d>& inliers_a,
                                   const std::vector<Eigen::Vector2d>& inliers_b) {
  const cv::Mat& A = pyr_a_[level];
  width_ = A.cols;
  height_ = A.rows;
  states_.assign(static_cast<size_t>(width_) * height_, State{});
  costs_.assign(states_.size(), kInvalidCost);
  // Edge-aware interpolation of the sparse inliers gives a second initial guess.
  cv::Mat flow;
  const double s = std::ldexp(1.0, -level);
  try {
    // OpenCV's interpolator keys matches by their rounded pixel; two in one
    // pixel leave one without a region, so fewer than K are reachable and it
    // reads NNlabels = -1 (matches[-1]: garbage flow or a crash). Coarse
    // levels merge many inliers, so keep one per pixel and K <= that count.
    std::vector<cv::Point2f> from, to;
    std::vector<uint8_t> taken(static_cast<size_t>(A.cols) * A.rows, 0);
    for (size_t k = 0; k < inliers_a.size(); ++k) {
      const cv::Point2f pf(static_cast<float>(inliers_a[k].x() * s - 0.5),
                           static_cast<float>(inliers_a[k].y() * s - 0.5));
      const int px = std::min(static_cast<int>(pf.x + 0.5f), A.cols - 1);
      const int py = std::min(static_cast<int>(pf.y + 0.5f), A.rows - 1);
      if (px < 0 || py < 0 || taken[static_cast<size_t>(py) * A.cols + px]) continue;
      taken[static_cast<size_t>(py) * A.cols + px] = 1;
      from.push_back(pf);
      to.emplace_back(static_cast<float>(inliers_b[k].x() * s - 0.5),
                      static_cast<float>(inliers_b[k].y() * s - 0.5));
    }
    if (from.size() < 8) throw cv::Exception(0, "too few distinct inlier pixels", "", "", 0);
    cv::Mat a8, b8, a3, b3;
    A.convertTo(a8, CV_8U, 255.0);
    pyr_b_[level].convertTo(b8, CV_8U, 255.0);
    cv::cvtColor(a8, a3, cv::COLOR_GRAY2BGR);
    cv::cvtColor(b8, b3, cv::COLOR_GRAY2BGR);
    auto interpolator = cv::ximgproc::createEdgeAwareInterpolator();
    interpolator->setK(std::min<int>(128, static_cast<int>(from.size())));
    interpolator->interpolate(a3, from, b3, to, flow);
  } catch (const cv::Exception& e) {
    spdlog::debug("EpiPM: edge-aware initialisation unavailable ({})", e.what());
    flow.release();
  }
  const LevelGeometry& g = geometry_[level];
#pragma omp parallel for num_threads(threads_) schedule(dynamic, 4)
  for (int y = 0; y < height_; ++y) {
    for (int x = 0; x < width_; ++x) {
      if (!Inside(level, x, y)) continue;
      const size_t idx = static_cast<size_t>(y) * width_ + x;
      State random;
      random.rho = model_.rho_lo + 0.5f * (Uniform(seed_, static_cast<uint32_t>(idx), 1) + 1.f) *
                                       (model_.rho_hi - model_.rho_lo);
      random.tau = model_.tau_lo + 0.5f * (Uniform(seed_, static_cast<uint32_t>(idx), 2) + 1.f) *
                                       (model_.tau_hi - model_.tau_lo);
      State best = random;
      float best_cost = Cost(level, x, y, random);
      if (!flow.empty()) {
        const cv::Vec2f d = flow.at<cv::Vec2f>(y, x);
        State guess;
        guess.rho =
            RhoFromTarget(g, x + 0.5f, y + 0.5f, x + 0.5f + d[0], y + 0.5f + d[1], &guess.tau);
        Clamp(&guess);
        const float c = Cost(level, x, y, guess);
        if (c < best_cost) {
          best = guess;
          best_cost = c;
        }
      }
      states_[idx] = best;
      costs_[idx] = best_cost;
    }
  }
}

void DirectionSolver::Upsample(int from_level) {
  const int level = from_level - 1;
  const int w = pyr_a_[level].cols, h = pyr_a_[level].rows;
  std::vector<State> fine(static_cast<size_t>(w) * h);
  std::vector<float> fine_costs(fine.size(), kInvalidCost);
  const int cw = width_, ch = height_;
#pragma omp parallel for num_threads(threads_) schedule(dynamic, 4)
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const int xc = std::min(x / 2, cw - 1), yc = std::min(y / 2, ch - 1);
      const State& c = states_[static_cast<size_t>(yc) * cw + xc];
      State s = c;
      // Extrapolate the coarse plane to the fine pixel centre, then rescale
      // the slant: w_fine = w_coarse / 2 because coordinates double.
      s.rho = c.rho + c.w1 * ((x + 0.5f) * 0.5f - (xc + 0.5f)) +
              c.w2 * ((y + 0.5f) * 0.5f - (yc + 0.5f));
      s.w1 = c.w1 * 0.5f;
      s.w2 = c.w2 * 0.5f;
      Clamp(&s);
      const size_t idx = static_cast<size_t>(y) * w + x;
      fine[idx] = s;
      if (Inside(level, x, y)) fine_costs[idx] = Cost(level, x, y, s);
    }
  }
  states_ = std::move(fine);
  costs_ = std::move(fine_costs);
  width_ = w;
  height_ = h;
}

void DirectionSolver::Iterate(int level, int iterations, float radius0, float slope0) {
  changed_.assign(states_.size(), -1);
  evaluated_.assign(states_.size(), -1);
  for (int it = 0; it < iterations; ++it) {
    // Red-black: neighbours at odd offsets have the other colour, so one
    // colour updates in parallel without races.
    for (int colour = 0; colour < 2; ++colour) {
      const Pass pass = MakePass(level, it, colour, radius0, slope0);
#pragma omp parallel for num_threads(threads_) schedule(dynamic, 4)
      for (int y = kHalfWindow; y < height_ - kHalfWindow; ++y) {
        const int x0 = kHalfWindow + ((kHalfWindow + y + colour) & 1);
        for (int x = x0; x < width_ - kHalfWindow; x += 2) UpdatePixel(pass, x, y);
      }
    }
  }
}

DirectionSolver::Pass DirectionSolver::MakePass(int level, int it, int colour, float radius0,
                                                float slope0) const {
  Pass pass;
  pass.level = level;
  pass.iteration = it;
  pass.stamp = 2 * it + colour;
  // The finest level starts from the upsampled solution and only polishes it:
  // the far (+-5) neighbours and two of the three random kinds per iteration
  // (the kinds cycle over iterations) cost 40 % of the stage there for about
  // 1-2 % of the verified matches (measured on fountain, temple, Herz-Jesus).
  pass.num_offsets = level == 0 ? 4 : 8;
  pass.num_random = level == 0 ? 1 : 3;
  pass.radius = std::max(radius0 * std::ldexp(1.f, -it), 0.25f);
  pass.slope = std::max(slope0 * std::ldexp(1.f, -it), 0.02f);
  pass.salt = static_cast<uint32_t>(level * 64 + it) * 16u + 7u;
  pass.rho_tol = 1e-5f * (model_.rho_hi - model_.rho_lo + 1e-6f);
  return pass;
}

void DirectionSolver::UpdatePixel(const Pass& pass, int x, int y) {
  const size_t idx = static_cast<size_t>(y) * width_ + x;
  Candidate best{states_[idx], costs_[idx]};
  const int last_evaluated = evaluated_[idx];
  evaluated_[idx] = pass.stamp;
  bool improved = PropagateNeighbours(pass, x, y, last_evaluated, &best);
  improved = TryRandomPerturbations(pass, x, y, idx, &best) || improved;
  if (improved) {
    states_[idx] = best.state;
    costs_[idx] = best.cost;
    changed_[idx] = pass.stamp;
  }
}

bool DirectionSolver::TryCandidate(int level, int x, int y, State candidate,
                                   Candidate* best) const {
  Clamp(&candidate);
  const float cost = Cost(level, x, y, candidate);
  if (!(cost < best->cost)) return false;
  *best = {candidate, cost};
  return true;
}

bool DirectionSolver::PropagateNeighbours(const Pass& pass, int x, int y, int last_evaluated,
                                          Candidate* best) const {
  static constexpr int kOffsets[8][2] = {{-1, 0}, {1, 0}, {0, -1}, {0, 1},
                                         {-5, 0}, {5, 0}, {0, -5}, {0, 5}};
  bool improved = false;
  for (int oi = 0; oi < pass.num_offsets; ++oi) {
    const auto& o = kOffsets[oi];
    const int nx = x + o[0], ny = y + o[1];
    if (nx < 0 || ny < 0 || nx >= width_ || ny >= height_) continue;
    const size_t nidx = static_cast<size_t>(ny) * width_ + nx;
    if (changed_[nidx] < last_evaluated) continue;
    // The neighbour's plane, moved to this pixel.
    const State& n = states_[nidx];
    State candidate = n;
    candidate.rho = n.rho - n.w1 * o[0] - n.w2 * o[1];
    const State& current = best->state;
    if (std::abs(candidate.rho - current.rho) <= pass.rho_tol && candidate.w1 == current.w1 &&
        candidate.w2 == current.w2 && candidate.tau == current.tau) {
      continue;
    }
    improved = TryCandidate(pass.level, x, y, candidate, best) || improved;
  }
  return improved;
}

bool DirectionSolver::TryRandomPerturbations(const Pass& pass, int x, int y, size_t idx,
                                             Candidate* best) const {
  float j_rho, j_tau;
  Jacobians(pass.level, x, y, best->state, &j_rho, &j_tau);
  bool improved = false;
  for (int kk = 0; kk < pass.num_random; ++kk) {
    const int k = (kk + pass.iteration) % 3;
    const uint32_t key = pass.salt + static_cast<uint32_t>(k) * 3u;
    const float u0 = Uniform(seed_ ^ key, static_cast<uint32_t>(idx), 11);
    const float u1 = Uniform(seed_ ^ key, static_cast<uint32_t>(idx), 12);
    const float u2 = Uniform(seed_ ^ key, static_cast<uint32_t>(idx), 13);
    State candidate = best->state;
    if (model_.homography_mode) {
      // Residual translation only; k selects x, y or both.
      if (k != 2) candidate.rho += u0 * pass.radius / j_rho;
      if (k != 1) candidate.tau += u1 * pass.radius / j_tau;
    } else {
      if (k != 1) candidate.rho += u0 * pass.radius / j_rho;
      if (k != 0) {
        candidate.w1 =
            std::clamp(candidate.w1 + u1 * pass.slope / j_rho, -2.f / j_rho, 2.f / j_rho);
        candidate.w2 =
            std::clamp(candidate.w2 + u2 * pass.slope / j_rho, -2.f / j_rho, 2.f / j_rho);
      }
    }
    improved = TryCandidate(pass.level, x, y, candidate, best) || improved;
  }
  return improved;
}

void DirectionSolver::Solve(const std::vector<Eigen::Vector2d>& inliers_a,
                            const std::vector<Eigen::Vector2d>& inliers_b) {
  const int levels = static_cast<int>(pyr_a_.size());
  for (int l = 0; l < levels; ++l) {
    geometry_[l] = ModelAtLevel(model_, l);
    const cv::Mat& A = pyr_a_[l];
    if (simd_) continue;  // The SIMD kernel sums A itself.
    window_sum_[l].assign(A.total(), 0.f);
    window_sum_sq_[l].assign(A.total(), 0.f);
    for (int y = kHalfWindow; y < A.rows - kHalfWindow; ++y) {
      for (int x = kHalfWindow; x < A.cols - kHalfWindow; ++x) {
        float sa = 0, saa = 0;
        for (int dy = -kHalfWindow; dy <= kHalfWindow; ++dy) {
          const float* arow = A.ptr<float>(y + dy) + x;
          for (int dx = -kHalfWindow; dx <= kHalfWindow; ++dx) {
            sa += arow[dx];
            saa += arow[dx] * arow[dx];
          }
        }
        window_sum_[l][static_cast<size_t>(y) * A.cols + x] = sa;
        window_sum_sq_[l][static_cast<size_t>(y) * A.cols + x] = saa;
      }
    }
  }
  const int top = levels - 1;
  InitCoarsest(top, inliers_a, inliers_b);
  const bool hmode = model_.homography_mode;
  // Coarsest: wide random search (32 px at full matching resolution); finer
  // levels only polish (2 px).
  Iterate(top, 6, 32.f * std::ldexp(1.f, -(top + 1)), hmode ? 0.f : 0.5f);
  for (int l = top; l > 0; --l) {
    Upsample(l);
    Iterate(l - 1, 3, 2.f, hmode ? 0.f : 0.1f);
  }
}

void DirectionSolver::Outputs(cv::Mat* warp, cv::Mat* zncc, cv::Mat* jacobian) const {
  *warp = cv::Mat(height_, width_, CV_32FC2, cv::Scalar(kNaN, kNaN));
  *zncc = cv::Mat(height_, width_, CV_32F, cv::Scalar(0));
  *jacobian = cv::Mat(height_, width_, CV_32FC4, cv::Scalar(0, 0, 0, 0));
  const LevelGeometry& g = geometry_[0];
  for (int y = 0; y < height_; ++y) {
    for (int x = 0; x < width_; ++x) {
      const size_t idx = static_cast<size_t>(y) * width_ + x;
      const float cost = costs_[idx];
      if (cost >= 2.f) continue;
      const State& s = states_[idx];
      const float px = x + 0.5f, py = y + 0.5f;
      const float* h = g.h;
      const float nx = h[0] * px + h[1] * py + h[2] + s.rho * g.e.x + s.tau * g.f.x;
      const float ny = h[3] * px + h[4] * py + h[5] + s.rho * g.e.y + s.tau * g.f.y;
      const float nz = h[6] * px + h[7] * py + h[8] + s.rho * g.e.z + s.tau * g.f.z;
      if (nz <= 1e-6f) continue;
      const float u = nx / nz, v = ny / nz;
      warp->at<cv::Vec2f>(y, x) = cv::Vec2f(u, v);
      zncc->at<float>(y, x) = 1.f - cost;
      // Columns of the homography H0 + e' w^T (see Cost) give d n / d q.
      const float cxx = h[0] + s.w1 * g.e.x, cxy = h[3] + s.w1 * g.e.y, cxz = h[6] + s.w1 * g.e.z;
      const float cyx = h[1] + s.w2 * g.e.x, cyy = h[4] + s.w2 * g.e.y, cyz = h[7] + s.w2 * g.e.z;
      const float inv = 1.f / nz;
      jacobian->at<cv::Vec4f>(y, x) = cv::Vec4f((cxx - u * cxz) * inv, (cyx - u * cyz) * inv,
                                                (cxy - v * cxz) * inv, (cyy - v * cyz) * inv);
    }
  }
}

cv::Mat DirectionSolver::Distinctiveness(const cv::Mat& gate) const {
  cv::Mat distinct(height_, width_, CV_32F, cv::Scalar(0));
  static constexpr float kSlides[] = {2, 3, 4, 6, 8, 11, 16};
  const bool hmode = model_.homography_mode;
  ForEachGatedCell(gate, [&](int x, int y, size_t idx) {
    const float cost = costs_[idx];
    const State& s = states_[idx];
    // How much worse the best alternative along the epipolar line (or, for
    // H, in x and y) is than the chosen match.
    float j_rho, j_tau;
    Jacobians(0, x, y, s, &j_rho, &j_tau);
    float alt = kInvalidCost;
    // The result is clamped at -0.5 (Match), so stop once it is reached.
    const float floor = cost - 0.5f;
    for (float d : kSlides) {
      if (alt <= floor) break;
      for (float sign : {-1.f, 1.f}) {
        State c = s;
        c.rho += sign * d / j_rho;
        alt = std::min(alt, Cost(0, x, y, c));
        if (hmode) {
          State t = s;
          t.tau += sign * d / j_tau;
          alt = std::min(alt, Cost(0, x, y, t));
        }
      }
    }
    distinct.at<float>(y, x) = alt >= 2.f ? 0.5f : alt - cost;
  });
  return distinct;
}

void DirectionSolver::RefineOffEpipolar(const cv::Mat& gate, cv::Mat* warp, cv::Mat* zncc) const {
  if (model_.homography_mode) return;  // tau already searches the second direction.
  constexpr int kSteps = static_cast<int>(kOffEpipolarPx / kOffEpipolarStepPx + 0.5f);
  ForEachGatedCell(gate, [&](int x, int y, size_t idx) {
    const State& s = states_[idx];
    // The epipolar line's direction at the match is d x_B / d rho.
    const cv::Vec2f along = ImageDerivative(0, x, y, s, geometry_[0].e);
    const float norm = std::sqrt(along[0] * along[0] + along[1] * along[1]);
    if (!(norm > 0.f)) return;
    const float normal_x = -along[1] / norm, normal_y = along[0] / norm;
    std::array<float, 2 * kSteps + 1> costs;
    costs[kSteps] = costs_[idx];
    int best = kSteps;
    for (int k = -kSteps; k <= kSteps; ++k) {
      if (k == 0) continue;
      const float t = k * kOffEpipolarStepPx;
      costs[k + kSteps] = Cost(0, x, y, s, t * normal_x, t * normal_y);
      if (costs[k + kSteps] < costs[best]) best = k + kSteps;
    }
    if (best == kSteps || costs[best] > costs[kSteps] - kOffEpipolarMinGain) return;
    float t = (best - kSteps) * kOffEpipolarStepPx;
    if (best > 0 && best < 2 * kSteps) {
      // Parabola through the best sample and its neighbours.
      const float cm = costs[best - 1], c = costs[best], cp = costs[best + 1];
      const float curvature = cm - 2.f * c + cp;
      if (curvature > 0.f && cm < kInvalidCost && cp < kInvalidCost) {
        t += std::clamp(0.5f * (cm - cp) / curvature, -0.5f, 0.5f) * kOffEpipolarStepPx;
      }
    }
    cv::Vec2f& w = warp->at<cv::Vec2f>(y, x);
    w[0] += t * normal_x;
    w[1] += t * normal_y;
    zncc->at<float>(y, x) = 1.f - costs[best];
  });
}

// Bilinear sample of a CV_32FC2 map at COLMAP position (x, y); NaN propagates.
cv::Vec2f SampleWarp(const cv::Mat& warp, float x, float y) {
  const float u = x - 0.5f, v = y - 0.5f;
  if (!(u >= 0.f && v >= 0.f && u <= warp.cols - 1 && v <= warp.rows - 1)) {
    return {kNaN, kNaN};
  }
  const int iu = std::min(static_cast<int>(u), warp.cols - 2 < 0 ? 0 : warp.cols - 2);
  const int iv = std::min(static_cast<int>(v), warp.rows - 2 < 0 ? 0 : warp.rows - 2);
  const float fu = u - iu, fv = v - iv;
  const int iu1 = std::min(iu + 1, warp.cols - 1), iv1 = std::min(iv + 1, warp.rows - 1);
  const cv::Vec2f a = warp.at<cv::Vec2f>(iv, iu), b = warp.at<cv::Vec2f>(iv, iu1);
  const cv::Vec2f c = warp.at<cv::Vec2f>(iv1, iu), d = warp.at<cv::Vec2f>(iv1, iu1);
  return (a * (1 - fu) + b * fu) * (1 - fv) + (c * (1 - fu) + d * fu) * fv;
}

// Immerkaer's fast noise estimate (1996) on a [0,1] grey image.
float EstimateNoiseSigma(const cv::Mat& grey) {
  if (grey.cols < 3 || grey.rows < 3) return 0.008f;
  const cv::Mat kernel = (cv::Mat_<float>(3, 3) << 1, -2, 1, -2, 4, -2, 1, -2, 1);
  cv::Mat response;
  cv::filter2D(grey, response, CV_32F, kernel);
  const double sum = cv::sum(cv::abs(response))[0];
  const double sigma = std::sqrt(M_PI / 2.0) * sum / (6.0 * grey.cols * grey.rows);
  return static_cast<float>(std::clamp(sigma, 0.001, 0.03));
}

// Drops connected components smaller than min_size: isolated blobs are
// usually wrong. 4-neighbours connect when the neighbour's warp is within
// kSpeckleTolerancePx of where this pixel's plane (jacobian, from Outputs)
// puts it; 1 px let more wrong blobs join on the synthetic orbit pair. A plain
// 1 px bound on the warp difference (as before) split every surface magnified
// more than 1x (the closer view under forward motion) into single cells.
constexpr float kSpeckleTolerancePx = 0.5f;
void SpeckleFilter(const cv::Mat& warp, const cv::Mat& jacobian, cv::Mat* cert, float min_cert,
                   int min_size) {
  const int w = cert->cols, h = cert->rows;
  std::vector<int> label(static_cast<size_t>(w) * h, -1);
  std::vector<int> stack, members;
  int next = 0;
  for (int start = 0; start < w * h; ++start) {
    if (label[start] >= 0 || cert->at<float>(start / w, start % w) <= min_cert) continue;
    stack.assign(1, start);
    members.clear();
    label[start] = next;
    while (!stack.empty()) {
      const int p = stack.back();
      stack.pop_back();
      members.push_back(p);
      const int px = p % w, py = p / w;
      const cv::Vec2f wp = warp.at<cv::Vec2f>(py, px);
      const cv::Vec4f jp = jacobian.at<cv::Vec4f>(py, px);
      const int nbrs[4][2] = {{-1, 0}, {1, 0}, {0, -1}, {0, 1}};
      for (const auto& o : nbrs) {
        const int nx = px + o[0], ny = py + o[1];
        if (nx < 0 || ny < 0 || nx >= w || ny >= h) continue;
        const int q = ny * w + nx;
        if (label[q] >= 0 || cert->at<float>(ny, nx) <= min_cert) continue;
        const cv::Vec2f wq = warp.at<cv::Vec2f>(ny, nx);
        const float ex = wq[0] - wp[0] - (jp[0] * o[0] + jp[1] * o[1]);
        const float ey = wq[1] - wp[1] - (jp[2] * o[0] + jp[3] * o[1]);
        if (std::abs(ex) > kSpeckleTolerancePx || std::abs(ey) > kSpeckleTolerancePx) continue;
        label[q] = next;
        stack.push_back(q);
      }
    }
    if (static_cast<int>(members.size()) < min_size) {
      for (int p : members) cert->at<float>(p / w, p % w) = 0.f;
    }
    ++next;
  }
}

std::vector<cv::Mat> BuildPyramid(const cv::Mat& base, int levels) {
  std::vector<cv::Mat> pyr{base};
  for (int l = 1; l < levels; ++l) {
    const cv::Mat& prev = pyr.back();
    const int w = prev.cols / 2, h = prev.rows / 2;
    if (w < 4 * kHalfWindow + 8 || h < 4 * kHalfWindow + 8) break;
    // Crop to even sizes so coordinates halve exactly (COLMAP convention).
    cv::Mat next;
    cv::resize(prev(cv::Rect(0, 0, 2 * w, 2 * h)), next, cv::Size(w, h), 0, 0, cv::INTER_AREA);
    pyr.push_back(next);
  }
  return pyr;
}

cv::Mat ToGreyFloat(const cv::Mat& image) {
  cv::Mat grey = image;
  if (image.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  if (image.channels() == 4) cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY);
  cv::Mat f;
  grey.convertTo(f, CV_32F, image.depth() == CV_16U ? 1.0 / 65535.0 : 1.0 / 255.0);
  return f;
}

// Builds the per-direction parameterisation from F (dense px, x_b^T F x_a = 0)
// and the inliers. Returns false (with a reason) when it is degenerate.
bool BuildModel(const Eigen::Matrix3d& F, const Eigen::Matrix3d& H, bool homography_mode,
                const std::vector<Eigen::Vector2d>& ia, const std::vector<Eigen::Vector2d>& ib,
                Model* model, std::string* reason) {
  model->homography_mode = homography_mode;
  const size_t n = ia.size();
  if (homography_mode) {
    model->H0 = H / H(2, 2);
    model->e = Eigen::Vector3d(1, 0, 0);
    model->f = Eigen::Vector3d(0, 1, 0);
  } else {
    // e' spans the left null space of F; M = [e']x F; H0 = M + e' v0^T with v0
    // fitted so H0 maps the inliers (the dominant plane).
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(F.transpose(), Eigen::ComputeFullV);
    Eigen::Vector3d e = svd.matrixV().col(2).normalized();
    Eigen::Matrix3d ex;
    ex << 0, -e.z(), e.y(), e.z(), 0, -e.x(), -e.y(), e.x(), 0;
    const Eigen::Matrix3d M = ex * (F / F.norm());
    Eigen::MatrixXd lhs(3 * n, 3);
    Eigen::VectorXd rhs(3 * n);
    for (size_t k = 0; k < n; ++k) {
      const Eigen::Vector3d q(ia[k].x(), ia[k].y(), 1), t(ib[k].x(), ib[k].y(), 1);
      const Eigen::Vector3d te = t.cross(e), tm = t.cross(M * q);
      // t x (M q + e (v0.q)) = 0  ->  (t x e) q^T v0 = -(t x M q).
      lhs.block<3, 3>(3 * k, 0) = te * q.transpose();
      rhs.segment<3>(3 * k) = -tm;
    }
    const Eigen::Vector3d v0 = lhs.colPivHouseholderQr().solve(rhs);
    model->H0 = M + e * v0.transpose();
    model->e = e;
    model->f = Eigen::Vector3d::Zero();
  }
  // Parallax of every inlier; normalise scale and the cheirality sign so the
  // third coordinate of H0 q + rho e' is about +1 at the inliers.
  std::vector<double> rhos, taus, zs;
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector3d hq = model->H0 * Eigen::Vector3d(ia[k].x(), ia[k].y(), 1);
    double rho, tau = 0;
    if (homography_mode) {
      rho = ib[k].x() * hq.z() - hq.x();
      tau = ib[k].y() * hq.z() - hq.y();
    } else {
      const Eigen::Vector3d t(ib[k].x(), ib[k].y(), 1);
      const Eigen::Vector3d u = t.cross(model->e), v = t.cross(hq);
      rho = u.squaredNorm() > 0 ? -u.dot(v) / u.squaredNorm() : 0.0;
    }
    rhos.push_back(rho);
    taus.push_back(tau);
    zs.push_back(hq.z() + rho * model->e.z() + tau * model->f.z());
  }
  std::vector<double> abs_z;
  int positive = 0;
  for (double z : zs) {
    abs_z.push_back(std::abs(z));
    positive += z > 0;
  }
  std::nth_element(abs_z.begin(), abs_z.begin() + n / 2, abs_z.end());
  const double median_z = abs_z[n / 2];
  if (!(median_z > 1e-12)) {
    *reason = "pair failed: degenerate plane-induced homography";
    return false;
  }
  const double sign = 2 * positive >= static_cast<int>(n) ? 1.0 : -1.0;
  const double kappa = sign / median_z;
  model->H0 *= kappa;
  model->e *= kappa;
  model->f *= kappa;
  if (homography_mode) {
    // z of H0 q is ~ +1 at the inliers now, so unit e' = (1,0,0), f' = (0,1,0)
    // make rho and tau residual shifts in B pixels.
    model->e = Eigen::Vector3d(1, 0, 0);
    model->f = Eigen::Vector3d(0, 1, 0);
    model->rho_lo = model->tau_lo = -kHomographyResidualPx;
    model->rho_hi = model->tau_hi = kHomographyResidualPx;
    return true;
  }
  // rho is invariant to the common scale of H0 and e'.
  std::vector<double> sorted = rhos;
  std::sort(sorted.begin(), sorted.end());
  const double lo = sorted[static_cast<size_t>(0.02 * (n - 1))];
  const double hi = sorted[static_cast<size_t>(0.98 * (n - 1))];
  double span = hi - lo;
  // Typical |d x_B / d rho| converts a minimum span of 8 px into rho units.
  std::vector<double> jac;
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector3d nq =
        model->H0 * Eigen::Vector3d(ia[k].x(), ia[k].y(), 1) + rhos[k] * model->e;
    const Eigen::Vector2d d =
        (model->e.head<2>() * nq.z() - nq.head<2>() * model->e.z()) / (nq.z() * nq.z());
    jac.push_back(d.norm());
  }
  std::nth_element(jac.begin(), jac.begin() + n / 2, jac.end());
  const double j = std::max(jac[n / 2], 1e-9);
  span = std::max(span, 8.0 / j);
  const double mid = 0.5 * (lo + hi);
  model->rho_lo = static_cast<float>(mid - 0.5 * span - 0.3 * span);
  model->rho_hi = static_cast<float>(mid + 0.5 * span + 0.3 * span);
  model->tau_lo = model->tau_hi = 0;
  return true;
}

// Cells whose match maps back to within check_dense px (two-way check) and
// whose 7x7 window in `grey` stands above twice the noise (SNR gate).
cv::Mat MutualCheckGate(const cv::Mat& fwd, const cv::Mat& bwd, const cv::Mat& grey,
                        float check_dense) {
  cv::Mat mean, sq;
  cv::boxFilter(grey, mean, CV_32F, cv::Size(7, 7));
  cv::boxFilter(grey.mul(grey), sq, CV_32F, cv::Size(7, 7));
  const float min_sigma = 2.f * EstimateNoiseSigma(grey);
  cv::Mat gate(fwd.size(), CV_8U, cv::Scalar(0));
  for (int y = 0; y < fwd.rows; ++y) {
    for (int x = 0; x < fwd.cols; ++x) {
      const cv::Vec2f p = fwd.at<cv::Vec2f>(y, x);
      if (std::isnan(p[0])) continue;
      const cv::Vec2f back = SampleWarp(bwd, p[0], p[1]);
      if (std::isnan(back[0])) continue;
      const float dx = back[0] - (x + 0.5f), dy = back[1] - (y + 0.5f);
      if (dx * dx + dy * dy > check_dense * check_dense) continue;
      const float m = mean.at<float>(y, x);
      const float sigma = std::sqrt(std::max(sq.at<float>(y, x) - m * m, 0.f));
      if (sigma < min_sigma) continue;
      gate.at<uchar>(y, x) = 1;
    }
  }
  return gate;
}

// The calibrated logistic certainty of the gated cells from their ZNCC and
// distinctiveness; 0 elsewhere.
cv::Mat Certainty(const cv::Mat& gate, const cv::Mat& zncc, const cv::Mat& distinct) {
  cv::Mat cert(gate.size(), CV_32F, cv::Scalar(0));
  for (int y = 0; y < gate.rows; ++y) {
    for (int x = 0; x < gate.cols; ++x) {
      if (!gate.at<uchar>(y, x)) continue;
      const float z = -8.1f + 10.9f * zncc.at<float>(y, x) +
                      4.65f * std::clamp(distinct.at<float>(y, x), -0.5f, 0.5f);
      cert.at<float>(y, x) = 1.f / (1.f + std::exp(-z));
    }
  }
  return cert;
}

// The warp scaled from dense px to the target's original px.
void ScaleWarp(const cv::Mat& warp, double sx, double sy, cv::Mat* out) {
  for (int y = 0; y < warp.rows; ++y) {
    for (int x = 0; x < warp.cols; ++x) {
      const cv::Vec2f p = warp.at<cv::Vec2f>(y, x);
      out->at<cv::Vec2f>(y, x) =
          cv::Vec2f(static_cast<float>(p[0] * sx), static_cast<float>(p[1] * sy));
    }
  }
}

// Every cell of both directions invalid, at the result's grid sizes.
void ClearWarp(DenseWarp* result) {
  result->warp_ab = cv::Mat(result->grid_a, CV_32FC2, cv::Scalar(kNaN, kNaN));
  result->warp_ba = cv::Mat(result->grid_b, CV_32FC2, cv::Scalar(kNaN, kNaN));
  result->cert_ab = cv::Mat::zeros(result->grid_a, CV_32F);
  result->cert_ba = cv::Mat::zeros(result->grid_b, CV_32F);
}

// An empty (all invalid) warp of the pair at the dense grids of its
// matching-resolution images ma, mb.
DenseWarp EmptyWarp(const MatchImage& a, const MatchImage& b, const cv::Mat& ma,
                    const cv::Mat& mb) {
  DenseWarp result;
  result.original_a = a.OriginalSize();
  result.original_b = b.OriginalSize();
  result.grid_a = cv::Size(ma.cols / 2, ma.rows / 2);
  result.grid_b = cv::Size(mb.cols / 2, mb.rows / 2);
  result.match_pixel_a = static_cast<double>(result.original_a.width) / ma.cols;
  result.match_pixel_b = static_cast<double>(result.original_b.width) / mb.cols;
  ClearWarp(&result);
  return result;
}

}  // namespace

cv::Mat ResizeForMatching(const cv::Mat& image, int max_size) {
  const int longest = std::max(image.cols, image.rows);
  const double scale = longest > max_size ? static_cast<double>(max_size) / longest : 1.0;
  const int w = std::max(2, static_cast<int>(std::lround(image.cols * scale / 2)) * 2);
  const int h = std::max(2, static_cast<int>(std::lround(image.rows * scale / 2)) * 2);
  if (w == image.cols && h == image.rows) return image;
  cv::Mat resized;
  cv::resize(image, resized, cv::Size(w, h), 0, 0,
             w < image.cols ? cv::INTER_AREA : cv::INTER_LINEAR);
  return resized;
}

EpiPMMatcher::EpiPMMatcher(MatchingOptions options, std::shared_ptr<FeatureCache> cache,
                           std::shared_ptr<GridFeatureCache> grid_cache)
    : options_(std::move(options)),
      cache_(cache ? std::move(cache) : std::make_shared<FeatureCache>()),
      grid_cache_(grid_cache ? std::move(grid_cache) : std::make_shared<GridFeatureCache>()),
      num_threads_(ResolveThreadCount(options_.num_threads)) {
  options_.Check();
}

DenseWarp EpiPMMatcher::Match(const MatchImage& a, const MatchImage& b) {
  const cv::Mat ma = ResizeForMatching(a.image, options_.max_image_size);
  const cv::Mat mb = ResizeForMatching(b.image, options_.max_image_size);
  DenseWarp result = EmptyWarp(a, b, ma, mb);

  const auto t0 = std::chrono::steady_clock::now();
  const auto since = [&t0] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  if (known_) {
    const auto known = known_->find({a.name, b.name});
    if (known != known_->end()) {
      MatchKnownGeometry(known->second, ma, mb, &result);
      spdlog::debug("EpiPM {} - {}: seeded by the known geometry ({:.2f} s)", a.name, b.name,
                    since());
      return result;
    }
  }
  const auto fa = cache_->Get(a.name, ma, options_);
  const auto fb = cache_->Get(b.name, mb, options_);
  const TwoViewGeometry geometry = EstimateTwoViewGeometry(*fa, *fb, options_);
  spdlog::debug("EpiPM {} - {}: {} SIFT matches, {} inliers{} ({:.2f} s)", a.name, b.name,
                geometry.num_matches, geometry.inliers_a.size(),
                geometry.homography_mode ? ", homography mode" : "", since());
  if (geometry.ok()) {
    result.failure = DenseStage(geometry, ma, mb, &result);
    // A few clustered inliers leave F loose away from them; the dense
    // matches pin it down everywhere.
    if (result.ok() && geometry.num_inliers < options_.dense_refit_max_inliers) {
      RefitAndRematch(ma, mb, &result);
    }
    return result;
  }
  if (!options_.coarse_seed) {
    result.failure = geometry.failure;
    return result;
  }
  // SIFT cannot seed the pair: coarse dense correlation gives a first F, the
  // dense stage on it gives many accurate matches, and F from those seeds the
  // final dense stage.
  const auto ga = grid_cache_->Get(a.name, ma, options_);
  const auto gb = grid_cache_->Get(b.name, mb, options_);
  const TwoViewGeometry coarse = EstimateCoarseGeometry(*ga, *gb, options_);
  spdlog::debug("EpiPM {} - {}: coarse seed {} matches, {} inliers ({:.2f} s)", a.name, b.name,
                coarse.num_matches, coarse.inliers_a.size(), since());
  if (!coarse.ok()) {
    result.failure = fmt::format("{}; coarse seed: {}", geometry.failure,
                                 coarse.failure.substr(coarse.failure.find(':') + 2));
    return result;
  }
  result.failure = DenseStage(coarse, ma, mb, &result);
  if (result.ok()) RefitAndRematch(ma, mb, &result);
  spdlog::debug("EpiPM {} - {}: coarse-seeded dense stage done ({:.2f} s)", a.name, b.name,
                since());
  return result;
}

void EpiPMMatcher::MatchKnownGeometry(const KnownPairGeometry& known, const cv::Mat& ma,
                                      const cv::Mat& mb, DenseWarp* result) const {
  // Matching px = original px * S (per axis: sizes are rounded to even).
  const auto scale = [](cv::Size matching, cv::Size original) {
    return Eigen::DiagonalMatrix<double, 3>(static_cast<double>(matching.width) / original.width,
                                            static_cast<double>(matching.height) / original.height,
                                            1.0);
  };
  const Eigen::DiagonalMatrix<double, 3> sa = scale(ma.size(), result->original_a);
  const Eigen::DiagonalMatrix<double, 3> sb = scale(mb.size(), result->original_b);
  TwoViewGeometry geometry;
  geometry.F = sb.inverse() * known.F * sa.inverse();
  const size_t n = std::min(known.points_a.size(), known.points_b.size());
  for (size_t k = 0; k < n; ++k) {
    geometry.inliers_a.push_back(sa.diagonal().head<2>().cwiseProduct(known.points_a[k]));
    geometry.inliers_b.push_back(sb.diagonal().head<2>().cwiseProduct(known.points_b[k]));
  }
  geometry.num_matches = geometry.num_inliers = static_cast<int>(n);
  if (n < 8) {
    result->failure = fmt::format("pair failed: the known geometry has {} correspondences", n);
    return;
  }
  result->failure = DenseStage(geometry, ma, mb, result);
}

void EpiPMMatcher::RefitAndRematch(const cv::Mat& ma, const cv::Mat& mb, DenseWarp* result) const {
  const TwoViewGeometry refit = GeometryFromWarp(*result, ma.size(), mb.size());
  ClearWarp(result);
  if (!refit.ok()) {
    result->failure = fmt::format("pair failed: the dense matches give no F ({})",
                                  refit.failure.substr(refit.failure.find(':') + 2));
    return;
  }
  result->failure = DenseStage(refit, ma, mb, result);
}

TwoViewGeometry EpiPMMatcher::GeometryFromWarp(const DenseWarp& warp, cv::Size size_a,
                                               cv::Size size_b) const {
  // Certain cells of A and their targets, at most ~4000 on a regular subgrid,
  // in matching pixels.
  const int certain = cv::countNonZero(warp.cert_ab >= SampleThreshold());
  const int step = std::max(1, static_cast<int>(std::sqrt(certain / 4000.0)));
  std::vector<Eigen::Vector2f> xa, xb;
  for (int y = 0; y < warp.grid_a.height; y += step) {
    for (int x = 0; x < warp.grid_a.width; x += step) {
      if (warp.cert_ab.at<float>(y, x) < SampleThreshold()) continue;
      const cv::Vec2f p = warp.warp_ab.at<cv::Vec2f>(y, x);
      const cv::Point2d q = warp.GridToOriginalA(x, y);
      xa.emplace_back(q.x / warp.match_pixel_a, q.y / warp.match_pixel_a);
      xb.emplace_back(p[0] / warp.match_pixel_b, p[1] / warp.match_pixel_b);
    }
  }
  return VerifyCorrespondences(xa, xb, size_a, size_b, options_.ransac_threshold_px, options_);
}

std::string EpiPMMatcher::DenseStage(const TwoViewGeometry& geometry, const cv::Mat& ma,
                                     const cv::Mat& mb, DenseWarp* out) const {
  DenseWarp& result = *out;
  // Dense px = matching px / 2 exactly (even matching sizes).
  const Eigen::DiagonalMatrix<double, 3> S(0.5, 0.5, 1.0);
  const Eigen::Matrix3d F = S.inverse() * geometry.F * S.inverse();
  const Eigen::Matrix3d H = S * geometry.H * S.inverse();
  std::vector<Eigen::Vector2d> ia, ib;
  for (size_t k = 0; k < geometry.inliers_a.size(); ++k) {
    ia.push_back(geometry.inliers_a[k] * 0.5);
    ib.push_back(geometry.inliers_b[k] * 0.5);
  }
  Model model_ab, model_ba;
  std::string reason;
  if (!BuildModel(F, H, geometry.homography_mode, ia, ib, &model_ab, &reason) ||
      !BuildModel(F.transpose(), H.inverse(), geometry.homography_mode, ib, ia, &model_ba,
                  &reason)) {
    return reason;
  }

  cv::Mat ga, gb;
  cv::resize(ToGreyFloat(ma), ga, result.grid_a, 0, 0, cv::INTER_AREA);
  cv::resize(ToGreyFloat(mb), gb, result.grid_b, 0, 0, cv::INTER_AREA);
  const std::vector<cv::Mat> pyr_a = BuildPyramid(ga, kNumLevels);
  const std::vector<cv::Mat> pyr_b = BuildPyramid(gb, kNumLevels);
  std::vector<cv::Mat> pa = pyr_a, pb = pyr_b;
  const size_t levels = std::min(pyr_a.size(), pyr_b.size());
  pa.resize(levels);
  pb.resize(levels);

  cv::Mat warp[2], zncc[2], jacobian[2];
  const bool simd = simd_ && kAvx2KernelCompiled && CpuHasAvx2Fma();
  DirectionSolver ab(pa, pb, model_ab, num_threads_, 0x1234u, simd);
  ab.Solve(ia, ib);
  ab.Outputs(&warp[0], &zncc[0], &jacobian[0]);
  DirectionSolver ba(pb, pa, model_ba, num_threads_, 0x5678u, simd);
  ba.Solve(ib, ia);
  ba.Outputs(&warp[1], &zncc[1], &jacobian[1]);
  const DirectionSolver* solver[2] = {&ab, &ba};

  // Two-way check at 3 matching px = 1.5 dense px, SNR gate, calibrated
  // logistic certainty (docs/DESIGN.md, "Matching"), speckle filter.
  const float check_dense = static_cast<float>(options_.mutual_check_px * 0.5);
  const cv::Mat* grey[2] = {&ga, &gb};
  cv::Mat* cert_out[2] = {&result.cert_ab, &result.cert_ba};
  cv::Mat* warp_out[2] = {&result.warp_ab, &result.warp_ba};
  const cv::Size original[2] = {result.original_b, result.original_a};
  const cv::Size grid_target[2] = {result.grid_b, result.grid_a};
  for (int d = 0; d < 2; ++d) {
    const cv::Mat& fwd = warp[d];
    const cv::Mat gate = MutualCheckGate(fwd, warp[1 - d], *grey[d], check_dense);
    const cv::Mat distinct = solver[d]->Distinctiveness(gate);
    if (options_.refine_off_epipolar) solver[d]->RefineOffEpipolar(gate, &warp[d], &zncc[d]);
    cv::Mat cert = Certainty(gate, zncc[d], distinct);
    SpeckleFilter(fwd, jacobian[d], &cert, 0.1f, 30);
    // Dense B px -> original B px.
    ScaleWarp(fwd, static_cast<double>(original[d].width) / grid_target[d].width,
              static_cast<double>(original[d].height) / grid_target[d].height, warp_out[d]);
    cert.copyTo(*cert_out[d]);
  }
  return "";
}

}  // namespace densesfm
