#pragma once
// Image dimensions from the file header (PNG, JPEG), without decoding pixels:
// importers need sizes for hundreds of large images.

#include <cstdint>
#include <filesystem>

namespace densesfm {

struct ImageSize {
  uint64_t width = 0;
  uint64_t height = 0;
};

// Throws Error naming the file when it cannot be read or is not PNG/JPEG.
ImageSize ReadImageSize(const std::filesystem::path& path);

// True for .png/.jpg/.jpeg (any case).
bool IsImageFileName(const std::filesystem::path& path);

}  // namespace densesfm
