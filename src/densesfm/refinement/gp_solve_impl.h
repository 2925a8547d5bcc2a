// Body of the GP solve, included by gp_solve.cc and gp_solve_avx2.cc (which
// define GP_SOLVE_NAME first). No include guard on purpose.
//   K = k(train, train) + noise I = L L^T,  k_Qr = k(train, test)
//   var(r) = 1 - |L^-1 k_Qr|^2,  alpha = K^-1 k_Qr,
//   scores = anchor_kernel^T alpha,  mass = 1^T alpha.

#include <Eigen/Cholesky>
#include <Eigen/Core>

namespace densesfm::gp {

void GP_SOLVE_NAME(const GpInput& in, const GpOutput& out) {
  using Matrix = Eigen::MatrixXf;
  using ConstMap = Eigen::Map<const Matrix>;
  const ConstMap train(in.train, in.channels, in.num_train);
  const ConstMap test(in.test, in.channels, in.num_test);
  const ConstMap anchor_kernel(in.anchor_kernel, in.num_train, in.num_anchors);
  Eigen::Map<Matrix> scores(out.scores, in.num_anchors, in.num_test);
  Eigen::Map<Eigen::VectorXf> variance(out.variance, in.num_test);
  Eigen::Map<Eigen::VectorXf> mass(out.mass, in.num_test);
  // Scratch kept per thread: sizes repeat from call to call.
  thread_local Matrix k_qq, k_qr;
  thread_local Eigen::LLT<Matrix> llt;
  const float inv_temperature = in.inv_temperature;
  const Eigen::Index n = in.num_train;
  // Only the lower triangle is read by the LLT, so only it gets the kernel.
  k_qq.resize(n, n);
  k_qq.triangularView<Eigen::Lower>() = train.transpose() * train;
  for (Eigen::Index j = 0; j < n; ++j) {
    auto column = k_qq.col(j).tail(n - j).array();
    column = ((column - 1.0f) * inv_temperature).exp();
  }
  k_qq.diagonal().array() += in.noise;
  llt.compute(k_qq);
  k_qr.noalias() = train.transpose() * test;
  k_qr = ((k_qr.array() - 1.0f) * inv_temperature).exp().matrix();
  llt.matrixL().solveInPlace(k_qr);
  variance = (1.0f - k_qr.colwise().squaredNorm().array()).matrix().transpose();
  llt.matrixU().solveInPlace(k_qr);
  scores.noalias() = anchor_kernel.transpose() * k_qr;
  mass = k_qr.colwise().sum().transpose();
}

}  // namespace densesfm::gp
