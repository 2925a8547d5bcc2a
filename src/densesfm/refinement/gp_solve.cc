#include "densesfm/refinement/gp_solve.h"

#define GP_SOLVE_NAME SolveGpPortable
#include "densesfm/refinement/gp_solve_impl.h"

namespace densesfm::gp {

#if !defined(DENSESFM_GP_AVX2)
void SolveGpAvx2(const GpInput& input, const GpOutput& output) { SolveGpPortable(input, output); }
#endif

bool GpAvx2Available() {
#if defined(DENSESFM_GP_AVX2)
  static const bool available =
      __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return available;
#else
  return false;
#endif
}

}  // namespace densesfm::gp
