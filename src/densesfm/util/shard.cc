#include "densesfm/util/shard.h"

#include <fmt/format.h>

#include "densesfm/util/error.h"
#include "densesfm/util/string_util.h"

namespace densesfm {

std::pair<size_t, size_t> Shard::Range(size_t total) const {
  // floor(total * i / count) without overflow: total = q * count + r.
  const size_t n = static_cast<size_t>(count), q = total / n, r = total % n;
  const auto bound = [&](int i) {
    return q * static_cast<size_t>(i) + r * static_cast<size_t>(i) / n;
  };
  return {bound(index), bound(index + 1)};
}

std::string Shard::ToString() const { return fmt::format("{}/{}", index, count); }

Shard ParseShard(std::string_view text, std::string_view what) {
  const size_t slash = text.find('/');
  if (slash != std::string_view::npos) {
    const auto index = ParseInt(text.substr(0, slash));
    const auto count = ParseInt(text.substr(slash + 1));
    if (index && count && *count >= 1 && *count <= 1000000 && *index >= 0 && *index < *count) {
      return {static_cast<int>(*index), static_cast<int>(*count)};
    }
  }
  ThrowError("{} '{}': expected I/N with 0 <= I < N (e.g. 0/4)", what, text);
}

}  // namespace densesfm
