// Body of the descriptor dot products, included by descriptor_dots.cc and
// descriptor_dots_avx2.cc (which define DESCRIPTOR_DOTS_NAME first). No
// include guard on purpose.
#include <Eigen/Core>

namespace densesfm::descriptor_dots {

void DESCRIPTOR_DOTS_NAME(const float* a, int rows, const float* b, int cols, int dim, float* out) {
  using RowMajor = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const Eigen::Map<const RowMajor> a_map(a, rows, dim);
  const Eigen::Map<const RowMajor> b_map(b, cols, dim);
  Eigen::Map<RowMajor> out_map(out, rows, cols);
  // Eigen's blocked GEMM: packed panels and register tiling, no horizontal sums.
  out_map.noalias() = a_map * b_map.transpose();
}

}  // namespace densesfm::descriptor_dots
