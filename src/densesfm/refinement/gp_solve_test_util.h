#pragma once
// GP problems at the kernel matcher's sizes for gp_solve_test.cc and
// bench/gp_solve_bench.cc.

#include <random>
#include <vector>

#include <Eigen/Core>

#include "densesfm/refinement/gp_solve.h"

namespace densesfm::gp_test {

// Unit feature columns that vary smoothly from column to column (as pixels of
// a patch do), so the kernel matrix is far from the identity and poorly
// conditioned like the matcher's: random unit vectors would give K ~ I.
inline Eigen::MatrixXf SmoothUnitColumns(int channels, int count, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> normal;
  Eigen::MatrixXf columns(channels, count);
  Eigen::VectorXf walk = Eigen::VectorXf::NullaryExpr(channels, [&] { return normal(rng); });
  for (int j = 0; j < count; ++j) {
    walk += 0.35f * Eigen::VectorXf::NullaryExpr(channels, [&] { return normal(rng); });
    columns.col(j) = walk.normalized();
  }
  return columns;
}

// 40 DAISY channels and 7 x 7 anchors, as the matcher uses.
struct GpProblem {
  Eigen::MatrixXf train, test, anchor_kernel;
  float inv_temperature = 5.0f;
  float noise = 0.1f;
};

inline GpProblem MakeGpProblem(int num_train, int num_test, unsigned seed) {
  GpProblem p;
  p.train = SmoothUnitColumns(40, num_train, seed);
  p.test = SmoothUnitColumns(40, num_test, seed + 1);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
  p.anchor_kernel = Eigen::MatrixXf::NullaryExpr(num_train, 49, [&] { return uniform(rng); });
  return p;
}

struct GpResult {
  Eigen::MatrixXf scores;
  Eigen::VectorXf variance, mass;
  bool operator==(const GpResult& other) const {
    return scores == other.scores && variance == other.variance && mass == other.mass;
  }
};

// Solves into *result (sized here) with the portable or the AVX2 build.
inline void SolveGpProblem(const GpProblem& p, bool avx2, GpResult* result) {
  gp::GpInput input;
  input.train = p.train.data();
  input.test = p.test.data();
  input.anchor_kernel = p.anchor_kernel.data();
  input.channels = static_cast<int>(p.train.rows());
  input.num_train = static_cast<int>(p.train.cols());
  input.num_test = static_cast<int>(p.test.cols());
  input.num_anchors = static_cast<int>(p.anchor_kernel.cols());
  input.inv_temperature = p.inv_temperature;
  input.noise = p.noise;
  result->scores.resize(input.num_anchors, input.num_test);
  result->variance.resize(input.num_test);
  result->mass.resize(input.num_test);
  const gp::GpOutput output{result->scores.data(), result->variance.data(), result->mass.data()};
  if (avx2) {
    gp::SolveGpAvx2(input, output);
  } else {
    gp::SolveGpPortable(input, output);
  }
}

inline GpResult SolveGpProblem(const GpProblem& p, bool avx2) {
  GpResult result;
  SolveGpProblem(p, avx2, &result);
  return result;
}

}  // namespace densesfm::gp_test
