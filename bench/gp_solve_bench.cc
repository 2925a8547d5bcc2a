// Google Benchmark of the kernel matcher's GP solve (refinement/gp_solve.h) at
// the matcher's sizes: 64 training pixels x 49 candidates (coarse stage, first
// iteration), 64 x 9 (second iteration) and 49 x 1 (fine stage); 40 DAISY
// channels, 49 anchors. Both builds, portable and AVX2/FMA.
//   gp_solve_bench [--benchmark_filter=...]

#include <cmath>
#include <random>
#include <vector>

#include <benchmark/benchmark.h>

#include "densesfm/refinement/gp_solve.h"

namespace {

constexpr int kChannels = 40;
constexpr int kAnchors = 49;

// Unit columns along a random walk, so neighbouring ones are similar as the
// pixels of a patch are.
std::vector<float> SmoothUnitColumns(int count, std::mt19937& rng) {
  std::normal_distribution<float> normal;
  std::vector<float> walk(kChannels), columns(static_cast<size_t>(kChannels) * count);
  for (float& w : walk) w = normal(rng);
  for (int j = 0; j < count; ++j) {
    float norm = 0.0f;
    for (float& w : walk) {
      w += 0.35f * normal(rng);
      norm += w * w;
    }
    for (int c = 0; c < kChannels; ++c) {
      columns[static_cast<size_t>(j) * kChannels + c] = walk[c] / std::sqrt(norm);
    }
  }
  return columns;
}

template <bool kAvx2>
void BM_GpSolve(benchmark::State& state) {
  using namespace densesfm::gp;
  if (kAvx2 && !GpAvx2Available()) {
    state.SkipWithError("no AVX2/FMA on this CPU");
    return;
  }
  const int num_train = static_cast<int>(state.range(0));
  const int num_test = static_cast<int>(state.range(1));
  std::mt19937 rng(1);
  const std::vector<float> train = SmoothUnitColumns(num_train, rng);
  const std::vector<float> test = SmoothUnitColumns(num_test, rng);
  std::vector<float> anchor_kernel(static_cast<size_t>(num_train) * kAnchors);
  std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
  for (float& a : anchor_kernel) a = uniform(rng);
  std::vector<float> scores(static_cast<size_t>(kAnchors) * num_test), variance(num_test),
      mass(num_test);
  GpInput input;
  input.train = train.data();
  input.test = test.data();
  input.anchor_kernel = anchor_kernel.data();
  input.channels = kChannels;
  input.num_train = num_train;
  input.num_test = num_test;
  input.num_anchors = kAnchors;
  const GpOutput output{scores.data(), variance.data(), mass.data()};
  for (auto _ : state) {
    if (kAvx2) {
      SolveGpAvx2(input, output);
    } else {
      SolveGpPortable(input, output);
    }
    benchmark::DoNotOptimize(scores.data());
    benchmark::ClobberMemory();
  }
}

BENCHMARK(BM_GpSolve<true>)->Name("GpSolve/avx2")->Args({64, 49})->Args({64, 9})->Args({49, 1});
BENCHMARK(BM_GpSolve<false>)->Name("GpSolve/portable")->Args({64, 49})->Args({64, 9})->Args({49, 1});

}  // namespace

BENCHMARK_MAIN();
