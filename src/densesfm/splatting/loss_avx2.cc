// The loss row kernels compiled with -mavx2 -mfma (loss.cc dispatches only
// when the CPU has both).
#include "densesfm/splatting/loss_kernels.h"

namespace densesfm::loss_internal {

RowKernels<float> Avx2FloatKernels() {
#if defined(__AVX2__) && defined(__FMA__)
  return MakeRowKernels<float, kAvx2>();
#else
  return {nullptr, nullptr, nullptr, nullptr};
#endif
}

}  // namespace densesfm::loss_internal
