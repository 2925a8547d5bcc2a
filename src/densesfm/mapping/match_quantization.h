#pragma once
// Turns pairwise dense matches into COLMAP keypoints and index matches by
// snapping them to an r-pixel grid at the matching resolution, as
// DetectorFreeSfM does: q = round(p / (r s)) * r s with s = original pixels per
// matching pixel. Matches in different pairs then share keypoints, which gives
// COLMAP multi-view tracks (paper: mean track length 2.11 -> 3.23 at r = 4).

#include <map>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/types.h"
#include "densesfm/sfm/track_builder.h"

namespace densesfm {

struct QuantizedMatches {
  std::map<image_t, std::vector<Eigen::Vector2f>> keypoints;  // Per image, COLMAP pixels.
  // Per input pair (same order), sorted (keypoint in image 1, keypoint in image
  // 2), one to one: each keypoint has at most one partner in the other image,
  // the one most of its raw matches agree on.
  std::vector<std::vector<std::pair<uint32_t, uint32_t>>> matches;
};

// `scale` maps image id -> original pixels per matching-resolution pixel.
// radius <= 0 disables snapping (keypoints are only deduplicated).
QuantizedMatches QuantizeMatches(const std::vector<ImagePairCoordinateMatches>& pairs,
                                 const std::map<image_t, double>& scale, double radius);

// Leaves about max_per_pair matches in every pair that has more (coarse poses
// need far fewer than dense matching gives, and COLMAP's mapper time grows
// with them). Each keypoint gets a fixed random draw in [0, 1); a pair with n
// matches keeps those whose two keypoints both draw below sqrt(max_per_pair /
// n). A keypoint kept in one pair is so in every pair with the same or a
// looser threshold, so the kept matches of an image use a consistent subset of
// its keypoints and COLMAP still forms multi-view tracks. (Keeping whole
// tracks instead does not cap anything: quantized keypoints chain most
// matches of a scene into a few giant components.) `pairs` gives the image ids
// of quantized.matches (same order). Returns the number of matches removed.
size_t CapMatchesPerPair(const std::vector<ImagePairCoordinateMatches>& pairs, size_t max_per_pair,
                         QuantizedMatches* quantized);

}  // namespace densesfm
