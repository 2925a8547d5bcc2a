#pragma once
// Shared helpers of the libFuzzer targets. Contract under test: a reader either
// returns or throws densesfm::Error; any other exception, crash or sanitizer
// report is a finding.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "densesfm/util/error.h"

namespace densesfm::fuzz {

// A per-process scratch folder (removed at exit): inputs are written there
// because the readers under test take paths.
const std::filesystem::path& ScratchDir();

void WriteBytes(const std::filesystem::path& path, std::string_view bytes);
std::string ReadBytes(const std::filesystem::path& path);

// The hand-written two-camera model of tests/data/io/small-model, used for the
// files a target does not fuzz.
extern const char* const kCamerasTxt;
extern const char* const kImagesTxt;
extern const char* const kPoints3DTxt;

inline std::string_view AsView(const uint8_t* data, size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

// Runs `body`, swallowing only the documented failure mode.
template <typename Body>
void ExpectOnlyError(Body&& body) {
  try {
    body();
  } catch (const densesfm::Error&) {
  }
}

}  // namespace densesfm::fuzz
