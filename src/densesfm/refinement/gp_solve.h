#pragma once
// The Gaussian-process posterior of the kernel matcher (kernel_matcher.h) on
// raw column-major float arrays. Two builds of the same code exist: a
// portable one and one compiled for AVX2/FMA (gp_solve_avx2.cc) whose Eigen
// lives in a renamed namespace, so the two sets of Eigen template
// instantiations cannot be merged by the linker. This header must not
// include Eigen.

namespace densesfm::gp {

struct GpInput {
  const float* train = nullptr;          // channels x num_train, unit columns.
  const float* test = nullptr;           // channels x num_test, unit columns.
  const float* anchor_kernel = nullptr;  // num_train x num_anchors.
  int channels = 0;
  int num_train = 0;
  int num_test = 0;
  int num_anchors = 0;
  float inv_temperature = 5.0f;  // 1 / T of k = exp((cos - 1) / T).
  float noise = 0.1f;            // sigma_n^2 added to the Gram diagonal.
};

struct GpOutput {
  float* scores = nullptr;    // num_anchors x num_test.
  float* variance = nullptr;  // num_test.
  float* mass = nullptr;      // num_test: sum of the posterior weights.
};

// Portable build.
void SolveGpPortable(const GpInput& input, const GpOutput& output);
// AVX2/FMA build; only call when GpAvx2Available().
void SolveGpAvx2(const GpInput& input, const GpOutput& output);
// True when the AVX2 build was compiled in and the CPU has AVX2 and FMA.
bool GpAvx2Available();

}  // namespace densesfm::gp
