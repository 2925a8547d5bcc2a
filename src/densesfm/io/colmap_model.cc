#include "densesfm/io/colmap_model.h"

#include <array>
#include <string>
#include <system_error>
#include <vector>

#include <fmt/ranges.h>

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

void CheckColmapModelDir(const std::filesystem::path& dir) {
  if (IsColmapModelDir(dir)) return;
  std::error_code ec;
  if (!std::filesystem::exists(dir, ec)) {
    ThrowError("{}: not a COLMAP model (the folder does not exist)", dir.string());
  }
  for (const char* ext : {".bin", ".txt"}) {
    if (CountFiles(dir, ext) == 0) continue;
    std::vector<std::string> present, missing;
    for (const char* stem : kStems) {
      (Exists(dir / (std::string(stem) + ext)) ? present : missing)
          .push_back(stem + std::string(ext));
    }
    ThrowError("{}: incomplete COLMAP model: has {} but not {}", dir.string(),
               fmt::join(present, ", "), fmt::join(missing, ", "));
  }
  ThrowError("{}: not a COLMAP model (no cameras/images/points3D .bin or .txt)", dir.string());
}

}  // namespace densesfm
