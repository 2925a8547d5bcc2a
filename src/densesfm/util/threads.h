#pragma once
// The thread count every stage's `num_threads` option resolves to.

#include <algorithm>
#include <thread>

namespace densesfm {

// `requested` when positive, otherwise every hardware thread (at least 1).
inline int ResolveThreadCount(int requested) {
  if (requested > 0) return requested;
  return static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
}

}  // namespace densesfm
