#pragma once
// Sparse two-view geometry that seeds the dense stage: SIFT (RootSIFT), mutual
// nearest neighbours with a ratio test, and MAGSAC++ fundamental matrix with
// the failure gates of docs/DESIGN.md "Matching". Weakly textured images get a
// second, much lower SIFT contrast threshold when the first leaves few
// keypoints; F is trusted only with enough inliers that are spread out (not a
// degenerate cluster).

#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "densesfm/matching/matching_options.h"

namespace densesfm {

struct SiftFeatures {
  std::vector<Eigen::Vector2f> xy;  // COLMAP convention, in the image SIFT ran on.
  cv::Mat descriptors;              // CV_32F, RootSIFT rows.
  cv::Size image_size;
  double contrast_threshold = 0;  // The one used (after the weak-texture fallback).
};

// SIFT descriptors (rows) to RootSIFT in place: CV_32F rows of unit L2 norm.
void ToRootSift(cv::Mat* descriptors);

// image: 8-bit grey or BGR. Re-extracts at options.sift_fallback_contrast_threshold
// when fewer than min(options.sift_min_keypoints, max_features / 2) are found.
SiftFeatures ExtractSiftFeatures(const cv::Mat& image, const MatchingOptions& options,
                                 int max_features = -1);

// Mutual nearest neighbours passing the ratio test: pairs (index in a, index in b).
std::vector<std::pair<int, int>> MatchSiftFeatures(const SiftFeatures& a, const SiftFeatures& b,
                                                   double ratio);

struct TwoViewGeometry {
  std::string failure;                          // Empty on success.
  Eigen::Matrix3d F = Eigen::Matrix3d::Zero();  // x_b^T F x_a = 0 (COLMAP px).
  Eigen::Matrix3d H = Eigen::Matrix3d::Identity();
  bool homography_mode = false;
  int num_matches = 0;  // Mutual NN + ratio matches.
  int num_inliers = 0;  // MAGSAC F inliers among them (also set on failure).
  // Smaller of the two images' inlier convex-hull areas over the image area.
  double hull_share = 0;
  std::vector<Eigen::Vector2d> inliers_a, inliers_b;

  bool ok() const { return failure.empty(); }
};

TwoViewGeometry EstimateTwoViewGeometry(const SiftFeatures& a, const SiftFeatures& b,
                                        const MatchingOptions& options);

// MAGSAC++ F (threshold in pixels) from putative correspondences xa[k] <-> xb[k],
// with the inlier-count, inlier-ratio and spread gates of EstimateTwoViewGeometry,
// then the homography-mode test.
TwoViewGeometry VerifyCorrespondences(const std::vector<Eigen::Vector2f>& xa,
                                      const std::vector<Eigen::Vector2f>& xb, cv::Size size_a,
                                      cv::Size size_b, double ransac_threshold_px,
                                      const MatchingOptions& options);

// Thread-safe in-memory cache: features are extracted once per image.
class FeatureCache {
 public:
  // Key: image name plus size (the same name at another size is another entry).
  std::shared_ptr<const SiftFeatures> Get(const std::string& name, const cv::Mat& image,
                                          const MatchingOptions& options);

 private:
  std::mutex mutex_;
  std::unordered_map<std::string, std::shared_ptr<const SiftFeatures>> cache_;
};

}  // namespace densesfm
