// The GP solve compiled with -mavx2 -mfma (CMakeLists.txt). Eigen is renamed
// so that none of its (inline, template) functions built here for AVX2 can
// replace the portable ones elsewhere in the program, or the reverse.
#include "densesfm/refinement/gp_solve.h"

#define Eigen DensesfmEigenAvx2
#define GP_SOLVE_NAME SolveGpAvx2
#include "densesfm/refinement/gp_solve_impl.h"
