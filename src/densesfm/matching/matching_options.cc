#include "densesfm/matching/matching_options.h"

#include "densesfm/util/error.h"

namespace densesfm {

MatcherName ParseMatcherName(const std::string& name) {
  MatcherName out;
  static const std::string kTorch = "torchscript:";
  if (name == "epipm") return out;
  if (name.rfind(kTorch, 0) == 0 && name.size() > kTorch.size()) {
    out.kind = MatcherName::Kind::kTorchScript;
    out.path = name.substr(kTorch.size());
    return out;
  }
  ThrowError(
      "invalid matching option: unknown matcher '{}' (expected 'epipm' or "
      "'torchscript:PATH')",
      name);
}

PairSelection ParsePairSelection(const std::string& text) {
  PairSelection out;
  static const std::string kSequential = "sequential:";
  if (text == "auto") return out;
  if (text == "exhaustive") {
    out.kind = PairSelection::Kind::kExhaustive;
    return out;
  }
  if (text == "retrieval") {
    out.kind = PairSelection::Kind::kRetrieval;
    return out;
  }
  if (text.rfind(kSequential, 0) == 0) {
    const std::string k = text.substr(kSequential.size());
    if (!k.empty() && k.size() <= 6 && k.find_first_not_of("0123456789") == std::string::npos &&
        std::stoi(k) >= 1) {
      out.kind = PairSelection::Kind::kSequential;
      out.sequential_neighbours = std::stoi(k);
      return out;
    }
  }
  ThrowError(
      "invalid matching option: pair selection '{}' (expected 'auto', 'exhaustive', 'retrieval' "
      "or 'sequential:K' with K >= 1)",
      text);
}

int MatchingOptions::EffectiveNmsRadius(double original_pixels) const {
  if (nms_radius >= 0) return nms_radius;
  return original_pixels >= 1.0e6 ? 4 : 2;
}

void MatchingOptions::Check() const {
  ParseMatcherName(matcher);
  ParsePairSelection(pair_selection);
  DENSESFM_CHECK_OPTION("matching", retrieval_shortlist >= 1);
  DENSESFM_CHECK_OPTION("matching", max_image_size >= 64);
  DENSESFM_CHECK_OPTION("matching", nms_radius >= -1);
  DENSESFM_CHECK_OPTION("matching", certainty_threshold <= 1.0);
  DENSESFM_CHECK_OPTION("matching", max_matches_per_pair >= 0);
  DENSESFM_CHECK_OPTION("matching", mutual_check_px > 0.0);
  DENSESFM_CHECK_OPTION("matching", subpixel_max_image_size >= 0);
  DENSESFM_CHECK_OPTION("matching", subpixel_window_radius >= 1 && subpixel_window_radius <= 32);
  DENSESFM_CHECK_OPTION("matching", subpixel_min_zncc >= -1.0 && subpixel_min_zncc <= 1.0);
  DENSESFM_CHECK_OPTION("matching", num_threads == -1 || num_threads >= 1);
  DENSESFM_CHECK_OPTION("matching", sift_max_features >= 100);
  DENSESFM_CHECK_OPTION("matching", sift_contrast_threshold > 0.0);
  DENSESFM_CHECK_OPTION("matching", sift_min_keypoints >= 0);
  DENSESFM_CHECK_OPTION("matching", sift_fallback_contrast_threshold > 0.0);
  DENSESFM_CHECK_OPTION("matching", sift_ratio > 0.0 && sift_ratio <= 1.0);
  DENSESFM_CHECK_OPTION("matching", ransac_threshold_px > 0.0);
  DENSESFM_CHECK_OPTION("matching", min_inliers >= 8);
  DENSESFM_CHECK_OPTION("matching", min_inlier_ratio >= 0.0 && min_inlier_ratio < 1.0);
  DENSESFM_CHECK_OPTION("matching", min_inlier_hull_share >= 0.0 && min_inlier_hull_share < 1.0);
  DENSESFM_CHECK_OPTION("matching", homography_inlier_share > 0.0);
  DENSESFM_CHECK_OPTION("matching", coarse_grid_stride >= 2);
  DENSESFM_CHECK_OPTION("matching", coarse_descriptor_size > 0.0);
  DENSESFM_CHECK_OPTION("matching", coarse_rotations >= 1 && coarse_rotations <= 36);
  DENSESFM_CHECK_OPTION("matching", coarse_ratio > 0.0 && coarse_ratio <= 1.0);
  DENSESFM_CHECK_OPTION("matching", coarse_ransac_threshold_px > 0.0);
  DENSESFM_CHECK_OPTION("matching", coarse_min_texture >= 0.0);
  DENSESFM_CHECK_OPTION("matching", dense_refit_max_inliers >= 0);
  DENSESFM_CHECK_OPTION("matching", exhaustive_max_images >= 2);
  DENSESFM_CHECK_OPTION("matching", pair_top_k >= 1);
}

}  // namespace densesfm
