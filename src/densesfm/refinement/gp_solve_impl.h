// Body of the GP solve, included by gp_solve.cc and gp_solve_avx2.cc (which
// define GP_SOLVE_NAME first). No include guard on purpose.
//   K = k(train, train) + noise I = L L^T,  k_Qr = k(train, test)
//   var(r) = 1 - |L^-1 k_Qr|^2,  alpha = K^-1 k_Qr,
//   scores = anchor_kernel^T alpha,  mass = 1^T alpha.
// Eigen does the matrix products. The Cholesky factorisation and the two
// triangular solves are written out on whole SIMD vectors (GCC vector
// extensions: 8 lanes in the AVX2 build, 4 in the portable one): at the
// matcher's sizes (64 training pixels, 49 candidates) they take half the time
// of Eigen's (docs/BENCHMARKS.md, "Refinement").

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include <Eigen/Core>

namespace densesfm::gp {
namespace {

#if defined(__AVX2__)
using Vec = float __attribute__((vector_size(32)));
#else
using Vec = float __attribute__((vector_size(16)));
#endif
constexpr int kLanes = static_cast<int>(sizeof(Vec) / sizeof(float));
// Accumulator vectors kept in flight: enough to hide the FMA latency.
constexpr int kInFlight = 8;

inline Vec Load(const float* p) {
  Vec v;
  std::memcpy(&v, p, sizeof v);
  return v;
}
inline void Store(float* p, Vec v) { std::memcpy(p, &v, sizeof v); }
inline Vec Splat(float x) {
  Vec v;
  for (int i = 0; i < kLanes; ++i) v[i] = x;
  return v;
}
inline int RoundUpToLanes(int n) { return (n + kLanes - 1) / kLanes * kLanes; }

// out[0..NV) = first[0..NV) - sum_k coefficient(k) * vectors(k)[0..NV) over
// k in [begin, end): the inner step of both the factorisation and the
// substitutions. With few vectors, several k run in separate accumulators.
template <int NV, typename Coefficient, typename Row>
void SubtractCombination(float* out, int begin, int end, Coefficient coefficient, Row row) {
  constexpr int kSets = NV >= kInFlight ? 1 : kInFlight / NV;
  Vec acc[kSets][NV];
  for (int v = 0; v < NV; ++v) acc[0][v] = Load(out + v * kLanes);
  for (int s = 1; s < kSets; ++s) {
    for (int v = 0; v < NV; ++v) acc[s][v] = Vec{};
  }
  int k = begin;
  for (; k + kSets <= end; k += kSets) {
    for (int s = 0; s < kSets; ++s) {
      const Vec c = Splat(coefficient(k + s));
      const float* x = row(k + s);
      for (int v = 0; v < NV; ++v) acc[s][v] -= c * Load(x + v * kLanes);
    }
  }
  for (; k < end; ++k) {
    const Vec c = Splat(coefficient(k));
    const float* x = row(k);
    for (int v = 0; v < NV; ++v) acc[0][v] -= c * Load(x + v * kLanes);
  }
  for (int v = 0; v < NV; ++v) {
    Vec sum = acc[0][v];
    for (int s = 1; s < kSets; ++s) sum += acc[s][v];
    Store(out + v * kLanes, sum);
  }
}

// Runs SubtractCombination over `num_vectors` vectors from `out` in chunks of
// at most kInFlight; row(k) gives the start of the same span in row k.
template <typename Coefficient, typename Row>
void SubtractCombinationSpan(float* out, int num_vectors, int begin, int end,
                             Coefficient coefficient, Row row) {
  for (int v = 0; v < num_vectors; v += kInFlight) {
    float* chunk = out + v * kLanes;
    const auto chunk_row = [&row, v](int k) { return row(k) + v * kLanes; };
    switch (std::min(kInFlight, num_vectors - v)) {
      case 8: SubtractCombination<8>(chunk, begin, end, coefficient, chunk_row); break;
      case 7: SubtractCombination<7>(chunk, begin, end, coefficient, chunk_row); break;
      case 6: SubtractCombination<6>(chunk, begin, end, coefficient, chunk_row); break;
      case 5: SubtractCombination<5>(chunk, begin, end, coefficient, chunk_row); break;
      case 4: SubtractCombination<4>(chunk, begin, end, coefficient, chunk_row); break;
      case 3: SubtractCombination<3>(chunk, begin, end, coefficient, chunk_row); break;
      case 2: SubtractCombination<2>(chunk, begin, end, coefficient, chunk_row); break;
      default: SubtractCombination<1>(chunk, begin, end, coefficient, chunk_row); break;
    }
  }
}

// Left-looking Cholesky in place: K is column-major with leading dimension ld
// (a multiple of kLanes, >= n) and only its lower triangle is read. Column j
// is K(:, j) - sum_{k<j} L(j, k) L(:, k), scaled; whole vectors are updated,
// so entries above the diagonal and rows n..ld-1 end up as scratch.
void FactorLower(float* K, int n, int ld) {
  const auto entry = [K, ld](int row, int col) { return K[row + static_cast<size_t>(col) * ld]; };
  for (int j = 0; j < n; ++j) {
    const int first_vector = j / kLanes;
    float* column = K + static_cast<size_t>(j) * ld;
    SubtractCombinationSpan(
        column + first_vector * kLanes, ld / kLanes - first_vector, 0, j,
        [&entry, j](int k) { return entry(j, k); },
        [K, ld, first_vector](int k) {
          return K + static_cast<size_t>(k) * ld + first_vector * kLanes;
        });
    // The kernel plus noise is positive definite; the floor only keeps
    // rounding from producing a NaN.
    const float diagonal = std::sqrt(std::max(column[j], 1e-20f));
    const float inverse = 1.0f / diagonal;
    for (int i = j + 1; i < n; ++i) column[i] *= inverse;
    column[j] = diagonal;
  }
}

// Solves L X = B (forward) or L^T X = B (backward) in place for the n rows of
// B, stored row-major with `stride` floats per row (a multiple of kLanes).
template <bool kForward>
void SolveRows(const float* L, int n, int ld, float* rows, int stride) {
  const auto entry = [L, ld](int row, int col) { return L[row + static_cast<size_t>(col) * ld]; };
  const auto row = [rows, stride](int k) { return rows + static_cast<size_t>(k) * stride; };
  for (int step = 0; step < n; ++step) {
    const int i = kForward ? step : n - 1 - step;
    float* out = rows + static_cast<size_t>(i) * stride;
    if (kForward) {
      SubtractCombinationSpan(
          out, stride / kLanes, 0, i, [&entry, i](int k) { return entry(i, k); }, row);
    } else {
      SubtractCombinationSpan(
          out, stride / kLanes, i + 1, n, [&entry, i](int k) { return entry(k, i); }, row);
    }
    const Vec inverse = Splat(1.0f / entry(i, i));
    for (int v = 0; v < stride / kLanes; ++v) {
      Store(out + v * kLanes, Load(out + v * kLanes) * inverse);
    }
  }
}

// out[r] = sum over the n rows of rows(i, r) (or of its square), r < count:
// a fixed order of additions (Eigen's column sums of this row-major map gave
// results that depended on the calls made before on the thread).
template <bool kSquared>
void SumRows(const float* rows, int n, int stride, int count, float* out) {
  thread_local std::vector<float, Eigen::aligned_allocator<float>> sums;
  sums.assign(static_cast<size_t>(stride), 0.0f);
  for (int i = 0; i < n; ++i) {
    const float* row = rows + static_cast<size_t>(i) * stride;
    for (int v = 0; v < stride; v += kLanes) {
      const Vec x = Load(row + v);
      Store(sums.data() + v, Load(sums.data() + v) + (kSquared ? x * x : x));
    }
  }
  std::copy_n(sums.data(), count, out);
}

}  // namespace

void GP_SOLVE_NAME(const GpInput& in, const GpOutput& out) {
  using Matrix = Eigen::MatrixXf;
  using ConstMap = Eigen::Map<const Matrix>;
  using StridedMap = Eigen::Map<Matrix, 0, Eigen::OuterStride<>>;
  using RowMajorMap =
      Eigen::Map<Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>, 0,
                 Eigen::OuterStride<>>;
  const ConstMap train(in.train, in.channels, in.num_train);
  const ConstMap test(in.test, in.channels, in.num_test);
  const ConstMap anchor_kernel(in.anchor_kernel, in.num_train, in.num_anchors);
  Eigen::Map<Matrix> scores(out.scores, in.num_anchors, in.num_test);
  Eigen::Map<Eigen::VectorXf> variance(out.variance, in.num_test);
  Eigen::Map<Eigen::VectorXf> mass(out.mass, in.num_test);
  const int n = in.num_train;
  const int ld = RoundUpToLanes(n);
  const int stride = RoundUpToLanes(in.num_test);
  const float inv_temperature = in.inv_temperature;
  // Scratch kept per thread: sizes repeat from call to call. Zeroed, so the
  // padding the vector loops read is finite. Aligned, because Eigen's
  // vectorised exp peels scalar iterations up to the first aligned address:
  // with malloc's alignment the same input gave slightly different results
  // on different threads and runs.
  thread_local std::vector<float, Eigen::aligned_allocator<float>> gram, rows;
  gram.assign(static_cast<size_t>(ld) * static_cast<size_t>(n), 0.0f);
  rows.assign(static_cast<size_t>(n) * static_cast<size_t>(stride), 0.0f);

  StridedMap k_qq(gram.data(), n, n, Eigen::OuterStride<>(ld));
  k_qq.triangularView<Eigen::Lower>() = train.transpose() * train;
  for (Eigen::Index j = 0; j < n; ++j) {
    auto column = k_qq.col(j).tail(n - j).array();
    column = ((column - 1.0f) * inv_temperature).exp();
  }
  k_qq.diagonal().array() += in.noise;
  FactorLower(gram.data(), n, ld);

  // k_Qr row by row (one training pixel per row), then L^-1 k_Qr, then alpha.
  RowMajorMap k_qr(rows.data(), n, in.num_test, Eigen::OuterStride<>(stride));
  k_qr.noalias() = train.transpose() * test;
  k_qr = ((k_qr.array() - 1.0f) * inv_temperature).exp().matrix();
  SolveRows<true>(gram.data(), n, ld, rows.data(), stride);
  SumRows<true>(rows.data(), n, stride, in.num_test, out.variance);
  variance = (1.0f - variance.array()).matrix();
  SolveRows<false>(gram.data(), n, ld, rows.data(), stride);
  scores.noalias() = anchor_kernel.transpose() * k_qr;
  SumRows<false>(rows.data(), n, stride, in.num_test, out.mass);
}

}  // namespace densesfm::gp
