#include "densesfm/refinement/gp_solve.h"

#define GP_SOLVE_NAME SolveGpPortable
#include "densesfm/refinement/gp_solve_impl.h"
#include "densesfm/util/cpu_features.h"

namespace densesfm::gp {

#if !defined(DENSESFM_GP_AVX2)
void SolveGpAvx2(const GpInput& input, const GpOutput& output) { SolveGpPortable(input, output); }
#endif

bool GpAvx2Available() {
#if defined(DENSESFM_GP_AVX2)
  return CpuHasAvx2Fma();
#else
  return false;
#endif
}

}  // namespace densesfm::gp
