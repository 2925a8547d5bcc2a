#pragma once
// One exception type for every user-facing failure. The CLI prints its message
// as a single line and exits non-zero, so messages name the file (and line) and
// the problem, e.g. "cameras.txt:3: unknown camera model 'FOO'".

#include <stdexcept>
#include <string>
#include <utility>

#include <fmt/format.h>

namespace densesfm {

class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

template <typename... Args>
[[noreturn]] void ThrowError(fmt::format_string<Args...> format, Args&&... args) {
  throw Error(fmt::format(format, std::forward<Args>(args)...));
}

}  // namespace densesfm

// Used by every Options::Check(): names the violated condition.
#define DENSESFM_CHECK_OPTION(options_name, condition)                                         \
  do {                                                                                         \
    if (!(condition)) {                                                                        \
      ::densesfm::ThrowError("invalid {} option: {} does not hold", options_name, #condition); \
    }                                                                                          \
  } while (false)
