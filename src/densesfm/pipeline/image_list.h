#pragma once
// Lists the input photos of a folder the way a careful user expects: every
// readable image below it (sorted by relative path); non-image, corrupt and
// truncated files skipped with a warning; of byte-identical copies the one
// with the shortest name kept, the others skipped with a warning; clear
// errors for a missing folder or fewer than two images. Each photo's EXIF
// focal-length tags are read from the same bytes.

#include <filesystem>
#include <string>
#include <vector>

#include <cstdint>

#include "densesfm/pipeline/exif_focal.h"

namespace densesfm {

struct ListedImage {
  std::string name;    // Path relative to the folder, '/'-separated (COLMAP's image name).
  std::string folder;  // Relative sub-folder ("" for the top level).
  uint64_t width = 0;  // After EXIF orientation, as the image is decoded.
  uint64_t height = 0;
  uint64_t content_hash = 0;  // 64-bit FNV-1a of the file's bytes.
  ExifFocalTags exif = {};    // The focal-length tags (camera_setup.h).
};

struct ImageListResult {
  std::vector<ListedImage> images;
  std::vector<std::string> warnings;  // One line per skipped file.
};

// Throws Error when the folder is missing or holds fewer than `min_images`
// usable images. Logs nothing: the caller reports the warnings once.
ImageListResult ListInputImages(const std::filesystem::path& dir, size_t min_images = 2);

// Case-insensitive check of the file extension against the formats OpenCV reads.
bool HasImageExtension(const std::filesystem::path& path);

}  // namespace densesfm
