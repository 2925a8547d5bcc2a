#include "densesfm/matching/descriptor_dots.h"

#define DESCRIPTOR_DOTS_NAME DotsPortable
#include "densesfm/matching/descriptor_dots_impl.h"
#include "densesfm/util/cpu_features.h"

namespace densesfm::descriptor_dots {

#if !defined(DENSESFM_DOTS_AVX2)
void DotsAvx2(const float* a, int rows, const float* b, int cols, int dim, float* out) {
  DotsPortable(a, rows, b, cols, dim, out);
}
#endif

bool Avx2Available() {
#if defined(DENSESFM_DOTS_AVX2)
  return CpuHasAvx2Fma();
#else
  return false;
#endif
}

}  // namespace densesfm::descriptor_dots
