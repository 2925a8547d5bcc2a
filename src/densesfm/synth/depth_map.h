#pragma once
// COLMAP's dense depth-map file format: an ASCII header "width&height&channels&"
// followed by float32 values, row-major, little-endian (channel-interleaved).

#include <filesystem>

#include <opencv2/core.hpp>

namespace densesfm {

// Writes a CV_32F (one channel) map atomically.
void WriteColmapDepthMap(const std::filesystem::path& path, const cv::Mat& depth);
// Reads a one-channel map as CV_32F; throws Error naming the file on bad input.
cv::Mat ReadColmapDepthMap(const std::filesystem::path& path);

}  // namespace densesfm
