#include "densesfm/io/colmap_model.h"

#include <array>
#include <system_error>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

constexpr std::array<const char*, 3> kStems = {"cameras", "images", "points3D"};

bool Exists(const std::filesystem::path& path) {
  std::error_code ec;
  return std::filesystem::is_regular_file(path, ec);
}

int CountFiles(const std::filesystem::path& dir, const char* ext) {
  int count = 0;
  for (const char* stem : kStems) count += Exists(dir / (std::string(stem) + ext)) ? 1 : 0;
  return count;
}

}  // namespace

Reconstruction ReadColmapModel(const std::filesystem::path& dir) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) {
    ThrowError("{}: model directory does not exist", dir.string());
  }
  // Any .bin file means a binary model; a missing sibling then gets its own
  // error from the binary reader rather than silently falling back to text.
  if (CountFiles(dir, ".bin") > 0) return ReadColmapModelBinary(dir);
  if (CountFiles(dir, ".txt") > 0) return ReadColmapModelText(dir);
  ThrowError("{}: no COLMAP model (expected cameras, images, points3D as .bin or .txt)",
             dir.string());
}

void WriteColmapModel(const Reconstruction& reconstruction, const std::filesystem::path& dir,
                      ModelFormat format) {
  if (format == ModelFormat::kBinary) {
    WriteColmapModelBinary(reconstruction, dir);
  } else {
    WriteColmapModelText(reconstruction, dir);
  }
}

bool IsColmapModelDir(const std::filesystem::path& dir) {
  return CountFiles(dir, ".bin") == 3 || CountFiles(dir, ".txt") == 3;
}

}  // namespace densesfm
