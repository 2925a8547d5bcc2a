#pragma once
// Median of a copy of `values`: the mean of the middle two for even sizes,
// +inf when empty.

#include <algorithm>
#include <cstddef>
#include <limits>
#include <vector>

namespace densesfm {

inline double Median(std::vector<double> values) {
  if (values.empty()) return std::numeric_limits<double>::infinity();
  const auto mid = static_cast<std::ptrdiff_t>(values.size() / 2);
  std::nth_element(values.begin(), values.begin() + mid, values.end());
  const double upper = values[static_cast<size_t>(mid)];
  if (values.size() % 2 == 1) return upper;
  return 0.5 * (*std::max_element(values.begin(), values.begin() + mid) + upper);
}

}  // namespace densesfm
