// The descriptor dot products compiled with -mavx2 -mfma (CMakeLists.txt).
// Eigen is renamed so that none of its inline template functions built here
// for AVX2 can replace the portable ones elsewhere in the program.
#include "densesfm/matching/descriptor_dots.h"

#define Eigen DensesfmEigenDotsAvx2
#define DESCRIPTOR_DOTS_NAME DotsAvx2
#include "densesfm/matching/descriptor_dots_impl.h"
