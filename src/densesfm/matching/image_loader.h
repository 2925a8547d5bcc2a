#pragma once
// Loads images for matching: any 8/16-bit grey, BGR or BGRA file becomes 8-bit
// BGR at the matching resolution, keeping the original size for coordinates.

#include <filesystem>
#include <optional>
#include <string>

#include "densesfm/matching/dense_matcher.h"

namespace densesfm {

// Converts a decoded image (CV_8U/CV_16U/CV_32F, 1/3/4 channels) to 8-bit BGR.
// 16-bit and float images are scaled by their range (float: [0, 1]).
cv::Mat ToBgr8(const cv::Mat& image);

// Reads image_dir/name; nullopt (with a warning naming the image) when the file
// is missing, unreadable or corrupt.
std::optional<MatchImage> LoadMatchImage(const std::filesystem::path& image_dir,
                                         const std::string& name, int max_image_size);

}  // namespace densesfm
