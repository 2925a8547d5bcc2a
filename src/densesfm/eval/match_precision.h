#pragma once
// How right a match store is: for each pair of images that the ground truth
// poses, the share of its matches within a Sampson distance of the true
// epipolar geometry (the "certainty that means something" a pair must show
// before mapping trusts it). The views' angle says how wide the baseline is.

#include <span>
#include <string>
#include <vector>

#include "densesfm/matching/match_store.h"
#include "densesfm/scene/reconstruction.h"

namespace densesfm {

struct PairMatchPrecision {
  std::string name_a, name_b;
  size_t num_matches = 0;
  size_t num_correct = 0;          // Within max_sampson_px of the GT geometry.
  double precision = 0.0;          // num_correct / num_matches.
  double median_sampson_px = 0.0;  // Of all its matches.
  double view_angle_deg = 0.0;     // Between the two optical axes.
};

struct MatchPrecisionSummary {
  double max_sampson_px = 2.0;
  std::vector<PairMatchPrecision> pairs;  // Matched pairs, in the store's order.
  size_t num_failed = 0;                  // Pairs the matcher refused.
  size_t num_without_gt = 0;              // Matched pairs with an image the GT lacks.
  size_t num_matches = 0, num_correct = 0;
  // Pairs below a precision, e.g. the 95 % a pair should reach.
  size_t NumPairsBelow(double precision) const;
};

// Images are matched by name; match coordinates are original pixels.
MatchPrecisionSummary EvaluateMatchPrecision(const Reconstruction& gt,
                                             std::span<const PairMatches> pairs,
                                             double max_sampson_px = 2.0);

}  // namespace densesfm
