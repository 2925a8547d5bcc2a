#pragma once
// All dot products between two sets of descriptors, the bulk of SIFT
// matching's time. Two builds of the same Eigen code exist (like the GP solve
// in refinement/gp_solve.h): a portable one and one compiled for AVX2/FMA in a
// renamed Eigen namespace, so the linker cannot mix their template
// instantiations. This header must not include Eigen.

namespace densesfm::descriptor_dots {

// out[i * cols + j] = <a row i, b row j> for rows x cols descriptors of `dim`
// floats each, a and b row-major and contiguous.
void DotsPortable(const float* a, int rows, const float* b, int cols, int dim, float* out);
// AVX2/FMA build; only call when Avx2Available().
void DotsAvx2(const float* a, int rows, const float* b, int cols, int dim, float* out);
bool Avx2Available();

// The fastest available build.
inline void Dots(const float* a, int rows, const float* b, int cols, int dim, float* out) {
  if (Avx2Available()) {
    DotsAvx2(a, rows, b, cols, dim, out);
  } else {
    DotsPortable(a, rows, b, cols, dim, out);
  }
}

}  // namespace densesfm::descriptor_dots
