// Google Benchmark of one bundle-adjustment residual with its Jacobians
// (ba/reprojection_cost.h): the analytic rotation and projection against
// automatic differentiation of the whole residual, for the two camera models
// densesfm runs use (SIMPLE_RADIAL for unknown, PINHOLE for given intrinsics).
//   reprojection_cost_bench [--benchmark_filter=...]

#include <memory>
#include <vector>

#include <benchmark/benchmark.h>

#include "densesfm/ba/reprojection_cost.h"

namespace {

using densesfm::ba_internal::kPoseSize;

template <typename Model, bool kAnalytic>
void BM_Residual(benchmark::State& state) {
  const Eigen::Vector2d observed(310.0, 245.0);
  const std::unique_ptr<ceres::CostFunction> cost(
      kAnalytic ? densesfm::ba_internal::ReprojectionCost<Model>::Create(observed)
                : densesfm::ba_internal::AutoDiffReprojectionCost<Model>::Create(observed));
  const Eigen::Quaterniond rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()));
  std::vector<double> pose = {rotation.x(), rotation.y(), rotation.z(), rotation.w(),
                              0.1,          -0.2,         0.3};
  std::vector<double> point = {0.2, -0.1, 5.0};
  std::vector<double> params(Model::kNumParams, 0.01);
  for (const int idx : Model::kFocalIdxs) params[idx] = 520.0;
  params[Model::kPrincipalPointIdxs[0]] = 320.0;
  params[Model::kPrincipalPointIdxs[1]] = 240.0;
  const double* parameters[] = {pose.data(), point.data(), params.data()};
  double residual[2];
  std::vector<double> j0(2 * kPoseSize), j1(2 * 3), j2(2 * Model::kNumParams);
  double* jacobians[] = {j0.data(), j1.data(), j2.data()};
  for (auto _ : state) {
    cost->Evaluate(parameters, residual, jacobians);
    benchmark::DoNotOptimize(residual);
    benchmark::DoNotOptimize(j0.data());
  }
}

BENCHMARK(BM_Residual<densesfm::SimpleRadialModel, true>)->Name("SimpleRadial/analytic");
BENCHMARK(BM_Residual<densesfm::SimpleRadialModel, false>)->Name("SimpleRadial/autodiff");
BENCHMARK(BM_Residual<densesfm::PinholeModel, true>)->Name("Pinhole/analytic");
BENCHMARK(BM_Residual<densesfm::PinholeModel, false>)->Name("Pinhole/autodiff");

}  // namespace

BENCHMARK_MAIN();
