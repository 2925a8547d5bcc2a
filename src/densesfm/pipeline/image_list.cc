#include "densesfm/pipeline/image_list.h"

#include <algorithm>
#include <fstream>
#include <iterator>
#include <map>
#include <set>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "densesfm/util/error.h"
#include "densesfm/util/jpeg_structure.h"
#include "densesfm/util/string_util.h"

namespace densesfm {
namespace {

// 64-bit FNV-1a; enough to spot copies of the same photo and photos that
// changed between a run and its --resume.
uint64_t HashBytes(std::string_view bytes) {
  uint64_t hash = 1469598103934665603ull;
  for (const char c : bytes) {
    hash ^= static_cast<unsigned char>(c);
    hash *= 1099511628211ull;
  }
  return hash;
}

std::optional<std::string> ReadFileBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return std::nullopt;
  return bytes;
}

// The decoded size, or a reason why the file cannot be used.
struct Decoded {
  uint64_t width = 0, height = 0;
  std::string problem;
};

Decoded DecodeForListing(const std::filesystem::path& file, const std::string& bytes) {
  Decoded result;
  if (HasJpegExtension(file.filename().string())) {
    if (const auto problem = JpegStructureProblem(bytes)) {
      result.problem = "JPEG " + *problem;
      return result;
    }
  }
  try {
    // Decoded from the file, not the buffer: imread applies the EXIF
    // orientation exactly as the matcher's loader does.
    const cv::Mat image = cv::imread(file.string(), cv::IMREAD_COLOR);
    if (image.empty()) {
      result.problem = "unreadable or corrupt image";
    } else {
      result.width = static_cast<uint64_t>(image.cols);
      result.height = static_cast<uint64_t>(image.rows);
    }
  } catch (const cv::Exception& e) {
    // OpenCV refuses e.g. headers that claim more than 2^30 pixels.
    result.problem = fmt::format("cannot decode ({})", e.err);
  }
  return result;
}

// Of identical copies, the shortest name (then the first in order) is kept:
// "017.jpg" over "017 copy.jpg".
bool PreferredName(const std::string& a, const std::string& b) {
  return a.size() != b.size() ? a.size() < b.size() : a < b;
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
  std::vector<ListedImage> usable;
  for (const auto& file : files) {
    // Lexical, so symlinked files keep the name they have in the folder.
    const std::string name = file.lexically_relative(dir).generic_string();
    if (!HasImageExtension(file)) {
      result.warnings.push_back(fmt::format("{}: not an image file, skipped", name));
      continue;
    }
    const std::optional<std::string> bytes = ReadFileBytes(file);
    if (!bytes) {
      result.warnings.push_back(fmt::format("{}: cannot read the file, skipped", name));
      continue;
    }
    const Decoded decoded = DecodeForListing(file, *bytes);
    if (!decoded.problem.empty()) {
      result.warnings.push_back(fmt::format("{}: {}, skipped", name, decoded.problem));
      continue;
    }
    ListedImage listed;
    listed.name = name;
    listed.folder = std::filesystem::path(name).parent_path().generic_string();
    listed.width = decoded.width;
    listed.height = decoded.height;
    listed.content_hash = HashBytes(*bytes);
    listed.exif = ReadExifFocalTags(*bytes);
    usable.push_back(std::move(listed));
  }
  std::map<uint64_t, std::string> kept_name;  // Per content hash.
  for (const ListedImage& image : usable) {
    const auto [it, inserted] = kept_name.emplace(image.content_hash, image.name);
    if (!inserted && PreferredName(image.name, it->second)) it->second = image.name;
  }
  for (ListedImage& image : usable) {
    const std::string& kept = kept_name.at(image.content_hash);
    if (kept == image.name) {
      result.images.push_back(std::move(image));
    } else {
      result.warnings.push_back(
          fmt::format("{}: identical to {}, skipped as a duplicate", image.name, kept));
    }
  }
  if (result.images.size() < min_images) {
    // The error is the only line the user sees, so it names what was skipped.
    const std::string skipped = result.warnings.empty()
                                    ? std::string()
                                    : fmt::format(" ({} file(s) skipped; first: {})",
                                                  result.warnings.size(), result.warnings.front());
    ThrowError("{}: found {} usable image(s), need at least {}{}", dir.string(),
               result.images.size(), min_images, skipped);
  }
  return result;
}

}  // namespace densesfm
