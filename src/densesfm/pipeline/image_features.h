#pragma once
// SIFT keypoints of one image at the matching resolution, with their
// positions in original pixels: what the sparse rescue and model merging
// match and lift to 3D through a model.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "densesfm/matching/matching_options.h"
#include "densesfm/matching/sparse_geometry.h"

namespace densesfm {

struct ImageFeatures {
  SiftFeatures sift;
  std::vector<Eigen::Vector2d> xy;  // Original pixels.
  cv::Mat pixels;                   // Matching resolution, BGR; empty unless asked for.
  double scale = 1.0;               // Original pixels per matching pixel.
};

// None when the image cannot be read. keep_pixels keeps the decoded image
// (for colours of new points).
std::optional<ImageFeatures> LoadImageFeatures(const std::filesystem::path& image_dir,
                                               const std::string& name,
                                               const MatchingOptions& matching, bool keep_pixels);

}  // namespace densesfm
