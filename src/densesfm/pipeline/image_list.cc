#include "densesfm/pipeline/image_list.h"

#include <algorithm>
#include <fstream>
#include <map>
#include <set>

#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "densesfm/util/error.h"
#include "densesfm/util/string_util.h"

namespace densesfm {
namespace {

// 64-bit FNV-1a of the file bytes; enough to spot copies of the same photo.
uint64_t HashFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  uint64_t hash = 1469598103934665603ull;
  char buffer[1 << 16];
  while (in) {
    in.read(buffer, sizeof(buffer));
    for (std::streamsize i = 0; i < in.gcount(); ++i) {
      hash ^= static_cast<unsigned char>(buffer[i]);
      hash *= 1099511628211ull;
    }
  }
  return hash;
}

}  // namespace

bool HasImageExtension(const std::filesystem::path& path) {
  static const std::set<std::string> kExtensions = {".jpg", ".jpeg", ".png", ".tif", ".tiff",
                                                    ".bmp", ".webp", ".pgm", ".ppm", ".pnm"};
  return kExtensions.count(ToLower(path.extension().string())) > 0;
}

ImageListResult ListInputImages(const std::filesystem::path& dir, size_t min_images) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) {
    ThrowError("{}: image folder does not exist or is not a folder", dir.string());
  }
  std::vector<std::filesystem::path> files;
  for (auto it = std::filesystem::recursive_directory_iterator(
           dir, std::filesystem::directory_options::skip_permission_denied, ec);
       !ec && it != std::filesystem::recursive_directory_iterator(); it.increment(ec)) {
    if (it->is_regular_file(ec)) files.push_back(it->path());
  }
  if (ec) ThrowError("{}: cannot list folder: {}", dir.string(), ec.message());
  std::sort(files.begin(), files.end());

  ImageListResult result;
  std::map<uint64_t, std::string> seen;
  for (const auto& file : files) {
    // Lexical, so symlinked files keep the name they have in the folder.
    const std::string name = file.lexically_relative(dir).generic_string();
    if (!HasImageExtension(file)) {
      result.warnings.push_back(fmt::format("{}: not an image file, skipped", name));
      continue;
    }
    // Decoding the header alone is not exposed by OpenCV 4.6; a reduced
    // decode keeps this cheap while still catching corrupt files.
    const cv::Mat image = cv::imread(file.string(), cv::IMREAD_COLOR);
    if (image.empty()) {
      result.warnings.push_back(fmt::format("{}: unreadable or corrupt image, skipped", name));
      continue;
    }
    const uint64_t hash = HashFile(file);
    if (const auto [it, inserted] = seen.emplace(hash, name); !inserted) {
      result.warnings.push_back(
          fmt::format("{}: identical to {}, skipped as a duplicate", name, it->second));
      continue;
    }
    ListedImage listed;
    listed.name = name;
    listed.folder = std::filesystem::path(name).parent_path().generic_string();
    listed.width = static_cast<uint64_t>(image.cols);
    listed.height = static_cast<uint64_t>(image.rows);
    result.images.push_back(std::move(listed));
  }
  for (const std::string& warning : result.warnings) spdlog::warn("{}", warning);
  if (result.images.size() < min_images) {
    ThrowError("{}: found {} usable image(s), need at least {}", dir.string(),
               result.images.size(), min_images);
  }
  return result;
}

}  // namespace densesfm
