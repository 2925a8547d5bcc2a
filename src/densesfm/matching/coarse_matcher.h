#pragma once
// Pose-free coarse matching for pairs whose SIFT keypoints cannot seed the
// dense stage (texture-poor surfaces, wide baselines). It follows the
// coarse-to-fine shape of the paper's dense matchers (Dense-SfM §3.1): dense
// SIFT descriptors on a regular grid of every textured cell, one global
// correlation of all cells of A against all cells of B at several in-plane
// rotations (one GEMM per rotation), mutual nearest neighbours with a ratio
// test, matches kept only at the dominant relative rotation, and MAGSAC++ for
// the fundamental matrix. The result seeds EpiPM exactly like SIFT's
// TwoViewGeometry; EpiPM then refines the matches locally (docs/DESIGN.md).

#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "densesfm/matching/matching_options.h"
#include "densesfm/matching/sparse_geometry.h"

namespace densesfm {

// Dense descriptors of one image at the matching resolution: the textured
// grid cells, each described at every in-plane rotation k * 360 / R degrees.
struct GridFeatures {
  std::vector<Eigen::Vector2f> xy;  // Cell centres, COLMAP convention.
  // One CV_32F matrix per rotation, rows aligned with xy, unit L2 norm.
  std::vector<cv::Mat> descriptors;
  cv::Size image_size;
};

// image: 8-bit grey or BGR at the matching resolution.
GridFeatures ExtractGridFeatures(const cv::Mat& image, const MatchingOptions& options);

struct CoarseMatch {
  int index_a = 0, index_b = 0;
  int rotation = 0;  // Index of B's rotation that matched A's upright cell.
};

// Mutual nearest neighbours over all of B's rotations, with the ratio test.
std::vector<CoarseMatch> MatchGridFeatures(const GridFeatures& a, const GridFeatures& b,
                                           double ratio);

// F (and H, homography mode) from the coarse matches with the same gates as
// EstimateTwoViewGeometry, in matching pixels; failure names the gate.
TwoViewGeometry EstimateCoarseGeometry(const GridFeatures& a, const GridFeatures& b,
                                       const MatchingOptions& options);

// Thread-safe cache: grid features are extracted once per image and size.
class GridFeatureCache {
 public:
  std::shared_ptr<const GridFeatures> Get(const std::string& name, const cv::Mat& image,
                                          const MatchingOptions& options);

 private:
  std::mutex mutex_;
  std::unordered_map<std::string, std::shared_ptr<const GridFeatures>> cache_;
};

}  // namespace densesfm
