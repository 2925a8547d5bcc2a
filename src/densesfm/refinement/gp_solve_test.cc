#include "densesfm/refinement/gp_solve.h"

#include <cmath>
#include <random>
#include <thread>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <gtest/gtest.h>

namespace densesfm::gp {
namespace {

// Unit feature columns that vary smoothly from column to column (as pixels of
// a patch do), so the kernel matrix is far from the identity and poorly
// conditioned like the matcher's: random unit vectors would give K ~ I.
Eigen::MatrixXf SmoothUnitColumns(int channels, int count, unsigned seed) {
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

struct Reference {
  Eigen::MatrixXd scores;
  Eigen::VectorXd variance, mass;
};

// The formulas of gp_solve_impl.h in double precision with Eigen's LLT.
Reference SolveInDouble(const Eigen::MatrixXf& train, const Eigen::MatrixXf& test,
                        const Eigen::MatrixXf& anchor_kernel, double inv_temperature,
                        double noise) {
  const Eigen::MatrixXd a = train.cast<double>(), b = test.cast<double>();
  const auto kernel = [inv_temperature](const Eigen::MatrixXd& x, const Eigen::MatrixXd& y) {
    return Eigen::MatrixXd((((x.transpose() * y).array() - 1.0) * inv_temperature).exp());
  };
  Eigen::MatrixXd k_qq = kernel(a, a);
  k_qq.diagonal().array() += noise;
  const Eigen::LLT<Eigen::MatrixXd> llt(k_qq);
  const Eigen::MatrixXd k_qr = kernel(a, b);
  const Eigen::MatrixXd half = llt.matrixL().solve(k_qr);
  const Eigen::MatrixXd alpha = llt.solve(k_qr);
  Reference ref;
  ref.variance = (1.0 - half.colwise().squaredNorm().array()).matrix().transpose();
  ref.scores = anchor_kernel.cast<double>().transpose() * alpha;
  ref.mass = alpha.colwise().sum().transpose();
  return ref;
}

// Training and test sizes of the matcher (64 x 49 coarse, 64 x 9 second
// iteration, 49 x 1 fine) and ones that exercise every remainder of the
// vector loops: sizes below, at and above one vector, a chunk (8 vectors)
// and two chunks.
TEST(GpSolve, BothBuildsMatchADoublePrecisionSolve) {
  const std::vector<std::pair<int, int>> sizes = {{64, 49}, {64, 9},  {49, 1},  {1, 1},
                                                  {3, 5},   {8, 8},   {9, 17},  {10, 70},
                                                  {65, 33}, {100, 130}, {140, 3}};
  constexpr int kChannels = 40;
  constexpr int kAnchors = 49;
  constexpr float kInvTemperature = 5.0f;
  constexpr float kNoise = 0.1f;
  for (const auto& [num_train, num_test] : sizes) {
    SCOPED_TRACE(testing::Message() << num_train << " training, " << num_test << " test columns");
    const Eigen::MatrixXf train = SmoothUnitColumns(kChannels, num_train, 1u + num_train);
    // Test columns near the training ones, as candidate positions are.
    Eigen::MatrixXf test = SmoothUnitColumns(kChannels, num_test, 7u + num_test);
    for (int j = 0; j < num_test; ++j) {
      test.col(j) = (test.col(j) + 2.0f * train.col(j % num_train)).normalized();
    }
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
    const Eigen::MatrixXf anchor_kernel =
        Eigen::MatrixXf::NullaryExpr(num_train, kAnchors, [&] { return uniform(rng); });
    const Reference ref = SolveInDouble(train, test, anchor_kernel, kInvTemperature, kNoise);

    GpInput input;
    input.train = train.data();
    input.test = test.data();
    input.anchor_kernel = anchor_kernel.data();
    input.channels = kChannels;
    input.num_train = num_train;
    input.num_test = num_test;
    input.num_anchors = kAnchors;
    input.inv_temperature = kInvTemperature;
    input.noise = kNoise;
    for (const bool avx2 : {false, true}) {
      if (avx2 && !GpAvx2Available()) continue;
      SCOPED_TRACE(avx2 ? "AVX2 build" : "portable build");
      Eigen::MatrixXf scores(kAnchors, num_test);
      Eigen::VectorXf variance(num_test), mass(num_test);
      const GpOutput output{scores.data(), variance.data(), mass.data()};
      if (avx2) {
        SolveGpAvx2(input, output);
      } else {
        SolveGpPortable(input, output);
      }
      // Float against double on a kernel matrix with condition up to ~1e3.
      const double scale = std::max(1.0, ref.scores.cwiseAbs().maxCoeff());
      EXPECT_LT((scores.cast<double>() - ref.scores).cwiseAbs().maxCoeff(), 2e-4 * scale);
      EXPECT_LT((variance.cast<double>() - ref.variance).cwiseAbs().maxCoeff(), 2e-4);
      EXPECT_LT((mass.cast<double>() - ref.mass).cwiseAbs().maxCoeff(),
                2e-4 * std::max(1.0, ref.mass.cwiseAbs().maxCoeff()));
    }
  }
}

struct Problem {
  Eigen::MatrixXf train, test, anchor_kernel;
};

Problem MakeProblem(int num_train, int num_test, unsigned seed) {
  Problem p;
  p.train = SmoothUnitColumns(40, num_train, seed);
  p.test = SmoothUnitColumns(40, num_test, seed + 1);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
  p.anchor_kernel = Eigen::MatrixXf::NullaryExpr(num_train, 49, [&] { return uniform(rng); });
  return p;
}

// Scores, variance and mass side by side.
std::vector<float> Solve(const Problem& p, bool avx2) {
  GpInput input;
  input.train = p.train.data();
  input.test = p.test.data();
  input.anchor_kernel = p.anchor_kernel.data();
  input.channels = static_cast<int>(p.train.rows());
  input.num_train = static_cast<int>(p.train.cols());
  input.num_test = static_cast<int>(p.test.cols());
  input.num_anchors = static_cast<int>(p.anchor_kernel.cols());
  const auto m = static_cast<size_t>(input.num_test);
  std::vector<float> out(static_cast<size_t>(input.num_anchors) * m + 2 * m);
  const GpOutput output{out.data(), out.data() + out.size() - 2 * m, out.data() + out.size() - m};
  if (avx2) {
    SolveGpAvx2(input, output);
  } else {
    SolveGpPortable(input, output);
  }
  return out;
}

// The refinement runs the solve on every thread with per-thread scratch
// space: the result must not depend on the thread or on the calls made on it
// before (an Eigen reduction once made it vary in the last bit, and with it
// the refined model from run to run).
TEST(GpSolve, ResultDoesNotDependOnThreadOrEarlierCalls) {
  const Problem coarse = MakeProblem(64, 49, 11);
  const Problem fine = MakeProblem(49, 1, 12);
  for (const bool avx2 : {false, true}) {
    if (avx2 && !GpAvx2Available()) continue;
    SCOPED_TRACE(avx2 ? "AVX2 build" : "portable build");
    std::vector<float> first;
    std::thread([&] { first = Solve(coarse, avx2); }).join();
    std::thread([&] {
      Solve(fine, avx2);
      EXPECT_EQ(Solve(coarse, avx2), first) << "after a fine-stage solve";
    }).join();
    // Scratch space left by other sizes (it is reallocated or reused).
    for (const int num_train : {1, 10, 33, 64, 100}) {
      for (const int num_test : {1, 9, 26, 49, 70}) {
        std::thread([&] {
          Solve(MakeProblem(num_train, num_test, 13), avx2);
          EXPECT_EQ(Solve(coarse, avx2), first) << "after " << num_train << " x " << num_test;
        }).join();
      }
    }
  }
}

}  // namespace
}  // namespace densesfm::gp
