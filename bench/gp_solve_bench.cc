// Google Benchmark of the kernel matcher's GP solve (refinement/gp_solve.h) at
// the matcher's sizes: 64 training pixels x 49 candidates (coarse stage, first
// iteration), 64 x 9 (second iteration) and 49 x 1 (fine stage); 40 DAISY
// channels, 49 anchors. Both builds, portable and AVX2/FMA.
//   gp_solve_bench [--benchmark_filter=...]

#include <benchmark/benchmark.h>

#include "densesfm/refinement/gp_solve_test_util.h"

namespace {

template <bool kAvx2>
void BM_GpSolve(benchmark::State& state) {
  using namespace densesfm;
  if (kAvx2 && !gp::GpAvx2Available()) {
    state.SkipWithError("no AVX2/FMA on this CPU");
    return;
  }
  const gp_test::GpProblem problem =
      gp_test::MakeGpProblem(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)), 1);
  gp_test::GpResult result;
  for (auto _ : state) {
    gp_test::SolveGpProblem(problem, kAvx2, &result);
    benchmark::DoNotOptimize(result.scores.data());
    benchmark::ClobberMemory();
  }
}

BENCHMARK(BM_GpSolve<true>)->Name("GpSolve/avx2")->Args({64, 49})->Args({64, 9})->Args({49, 1});
BENCHMARK(BM_GpSolve<false>)
    ->Name("GpSolve/portable")
    ->Args({64, 49})
    ->Args({64, 9})
    ->Args({49, 1});

}  // namespace

BENCHMARK_MAIN();
