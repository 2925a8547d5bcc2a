#pragma once
// One of N deterministic parts of a work list ("I/N", 0 <= I < N), so that a
// stage can be spread over independent processes (the tasks of a cluster
// array job) that agree on who does what without talking to each other.

#include <cstddef>
#include <string>
#include <string_view>
#include <utility>

namespace densesfm {

struct Shard {
  int index = 0;
  int count = 1;

  bool IsWhole() const { return count == 1; }
  // [begin, end) of this shard's contiguous block of a list of `total` items;
  // the blocks of 0..count-1 cover the list in order, sizes differ by <= 1.
  std::pair<size_t, size_t> Range(size_t total) const;
  std::string ToString() const;  // "I/N"
};

// Parses "I/N"; throws Error naming `what` (e.g. "--shard") when malformed.
Shard ParseShard(std::string_view text, std::string_view what);

}  // namespace densesfm
