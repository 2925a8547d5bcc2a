#include "densesfm/pipeline/image_features.h"

#include "densesfm/matching/image_loader.h"

namespace densesfm {

std::optional<ImageFeatures> LoadImageFeatures(const std::filesystem::path& image_dir,
                                               const std::string& name,
                                               const MatchingOptions& matching, bool keep_pixels) {
  std::optional<MatchImage> image = LoadMatchImage(image_dir, name, matching.max_image_size);
  if (!image) return std::nullopt;
  ImageFeatures features;
  features.sift = ExtractSiftFeatures(image->image, matching);
  if (keep_pixels) features.pixels = image->image;
  features.scale = static_cast<double>(image->OriginalSize().width) / image->image.cols;
  for (const Eigen::Vector2f& xy : features.sift.xy) {
    features.xy.push_back(xy.cast<double>() * features.scale);
  }
  return features;
}

}  // namespace densesfm
