#include "densesfm/refinement/gp_solve.h"

#include <cmath>
#include <thread>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <gtest/gtest.h>

#include "densesfm/refinement/gp_solve_test_util.h"

namespace densesfm::gp {
namespace {

using gp_test::GpProblem;
using gp_test::GpResult;
using gp_test::MakeGpProblem;
using gp_test::SolveGpProblem;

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
  const std::vector<std::pair<int, int>> sizes = {{64, 49}, {64, 9},    {49, 1}, {1, 1},
                                                  {3, 5},   {8, 8},     {9, 17}, {10, 70},
                                                  {65, 33}, {100, 130}, {140, 3}};
  for (const auto& [num_train, num_test] : sizes) {
    SCOPED_TRACE(testing::Message() << num_train << " training, " << num_test << " test columns");
    GpProblem problem = MakeGpProblem(num_train, num_test, 1u + num_train);
    // Test columns near the training ones, as candidate positions are.
    for (int j = 0; j < num_test; ++j) {
      auto column = problem.test.col(j);
      column = (column + 2.0f * problem.train.col(j % num_train)).normalized();
    }
    const Reference ref = SolveInDouble(problem.train, problem.test, problem.anchor_kernel,
                                        problem.inv_temperature, problem.noise);
    for (const bool avx2 : {false, true}) {
      if (avx2 && !GpAvx2Available()) continue;
      SCOPED_TRACE(avx2 ? "AVX2 build" : "portable build");
      const auto [scores, variance, mass] = SolveGpProblem(problem, avx2);
      // Float against double on a kernel matrix with condition up to ~1e3.
      const double scale = std::max(1.0, ref.scores.cwiseAbs().maxCoeff());
      EXPECT_LT((scores.cast<double>() - ref.scores).cwiseAbs().maxCoeff(), 2e-4 * scale);
      EXPECT_LT((variance.cast<double>() - ref.variance).cwiseAbs().maxCoeff(), 2e-4);
      EXPECT_LT((mass.cast<double>() - ref.mass).cwiseAbs().maxCoeff(),
                2e-4 * std::max(1.0, ref.mass.cwiseAbs().maxCoeff()));
    }
  }
}

// The refinement runs the solve on every thread with per-thread scratch
// space: the result must not depend on the thread or on the calls made on it
// before (an Eigen reduction once made it vary in the last bit, and with it
// the refined model from run to run).
TEST(GpSolve, ResultDoesNotDependOnThreadOrEarlierCalls) {
  const GpProblem coarse = MakeGpProblem(64, 49, 11);
  const GpProblem fine = MakeGpProblem(49, 1, 12);
  for (const bool avx2 : {false, true}) {
    if (avx2 && !GpAvx2Available()) continue;
    SCOPED_TRACE(avx2 ? "AVX2 build" : "portable build");
    GpResult first;
    std::thread([&] { first = SolveGpProblem(coarse, avx2); }).join();
    std::thread([&] {
      SolveGpProblem(fine, avx2);
      EXPECT_TRUE(SolveGpProblem(coarse, avx2) == first) << "after a fine-stage solve";
    }).join();
    // Scratch space left by other sizes (it is reallocated or reused).
    for (const int num_train : {1, 10, 33, 64, 100}) {
      for (const int num_test : {1, 9, 26, 49, 70}) {
        std::thread([&] {
          SolveGpProblem(MakeGpProblem(num_train, num_test, 13), avx2);
          EXPECT_TRUE(SolveGpProblem(coarse, avx2) == first)
              << "after " << num_train << " x " << num_test;
        }).join();
      }
    }
  }
}

}  // namespace
}  // namespace densesfm::gp
