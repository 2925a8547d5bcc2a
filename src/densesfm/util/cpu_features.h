#pragma once
// The run-time check that chooses the AVX2/FMA builds of the hot kernels.

namespace densesfm {

// True when the CPU executes AVX2 and FMA instructions (checked once).
inline bool CpuHasAvx2Fma() {
#if defined(__x86_64__) || defined(__i386__)
  static const bool has = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return has;
#else
  return false;
#endif
}

}  // namespace densesfm
