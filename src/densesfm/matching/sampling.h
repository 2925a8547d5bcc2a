#pragma once
// Turns a DenseWarp into verified point matches (Dense-SfM §3.1): SuperPoint-
// style NMS on certainty, a certainty threshold, an optional cap, and the
// bidirectional check ||p_a - W_ba(W_ab(p_a))|| <= eps_p (paper Eq. 2).

#include <vector>

#include <opencv2/core.hpp>

#include "densesfm/matching/dense_matcher.h"
#include "densesfm/matching/matching_options.h"

namespace densesfm {

// One match in ORIGINAL-image pixels, COLMAP convention.
struct PointMatch {
  float xa, ya, xb, yb, certainty;
};

struct SamplingOptions {
  int nms_radius_grid = 1;  // Radius in warp-grid cells (kernel 2r+1); 0 = no NMS.
  float certainty_threshold = 0.5f;
  int max_matches = 0;           // 0 = no cap; else the most certain are kept.
  double mutual_check_px = 3.0;  // In ORIGINAL pixels of A.
};

// Converts the stage options (pixel sizes at the matching resolution) for one
// warp; sample_threshold is the matcher's, used when the options leave it at -1.
SamplingOptions MakeSamplingOptions(const MatchingOptions& options, const DenseWarp& warp,
                                    float sample_threshold);

// Non-maximum suppression with two suppression rounds (SuperPoint simple_nms):
// returns the certainty where a cell is a local maximum, 0 elsewhere.
cv::Mat NonMaximumSuppression(const cv::Mat& certainty, int radius);

// Samples A->B cells and B->A cells (reported as (A, B) matches), keeps those
// passing the mutual check; sorted by decreasing certainty.
std::vector<PointMatch> SampleMatches(const DenseWarp& warp, const SamplingOptions& options);

// Bilinear sample of a CV_32FC2 warp on a grid at grid position (gx, gy),
// cell centres at integers; NaN when outside or touching a NaN cell.
cv::Vec2f SampleWarpBilinear(const cv::Mat& warp, double gx, double gy);

}  // namespace densesfm
