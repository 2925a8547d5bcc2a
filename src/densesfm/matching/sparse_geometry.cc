#include "densesfm/matching/sparse_geometry.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

namespace densesfm {
namespace {

cv::Mat ToGrey(const cv::Mat& image) {
  if (image.channels() == 1) return image;
  cv::Mat grey;
  cv::cvtColor(image, grey, image.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
  return grey;
}

}  // namespace

SiftFeatures ExtractSiftFeatures(const cv::Mat& image, const MatchingOptions& options,
                                 int max_features) {
  SiftFeatures features;
  features.image_size = image.size();
  if (image.empty()) return features;
  const int n = max_features > 0 ? max_features : options.sift_max_features;
  auto sift = cv::SIFT::create(n, 3, options.sift_contrast_threshold);
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  sift->detectAndCompute(ToGrey(image), cv::noArray(), keypoints, descriptors);
  // OpenCV may return slightly more than requested on response ties.
  features.xy.reserve(keypoints.size());
  for (const cv::KeyPoint& kp : keypoints) {
    features.xy.emplace_back(kp.pt.x + 0.5f, kp.pt.y + 0.5f);
  }
  // RootSIFT (Arandjelovic & Zisserman 2012): L1-normalise, then square root,
  // so L2 distance approximates the Hellinger kernel.
  descriptors.convertTo(descriptors, CV_32F);
  for (int r = 0; r < descriptors.rows; ++r) {
    float* row = descriptors.ptr<float>(r);
    double l1 = 0;
    for (int c = 0; c < descriptors.cols; ++c) l1 += std::abs(row[c]);
    const float inv = l1 > 0 ? static_cast<float>(1.0 / l1) : 0.f;
    for (int c = 0; c < descriptors.cols; ++c) row[c] = std::sqrt(std::abs(row[c]) * inv);
  }
  features.descriptors = descriptors;
  return features;
}

std::vector<std::pair<int, int>> MatchSiftFeatures(const SiftFeatures& a, const SiftFeatures& b,
                                                   double ratio) {
  std::vector<std::pair<int, int>> matches;
  if (a.descriptors.rows < 2 || b.descriptors.rows < 2) return matches;
  cv::BFMatcher matcher(cv::NORM_L2);
  std::vector<std::vector<cv::DMatch>> ab, ba;
  matcher.knnMatch(a.descriptors, b.descriptors, ab, 2);
  matcher.knnMatch(b.descriptors, a.descriptors, ba, 1);
  for (const auto& m : ab) {
    if (m.size() < 2) continue;
    if (m[0].distance > ratio * m[1].distance) continue;
    const int j = m[0].trainIdx;
    if (ba[j].empty() || ba[j][0].trainIdx != m[0].queryIdx) continue;
    matches.emplace_back(m[0].queryIdx, j);
  }
  return matches;
}

TwoViewGeometry EstimateTwoViewGeometry(const SiftFeatures& a, const SiftFeatures& b,
                                        const MatchingOptions& options) {
  TwoViewGeometry geometry;
  const auto matches = MatchSiftFeatures(a, b, options.sift_ratio);
  geometry.num_matches = static_cast<int>(matches.size());
  if (geometry.num_matches < options.min_inliers) {
    geometry.failure = fmt::format("pair failed: only {} SIFT matches (need {})",
                                   geometry.num_matches, options.min_inliers);
    return geometry;
  }
  std::vector<cv::Point2f> pa, pb;
  for (const auto& [i, j] : matches) {
    pa.emplace_back(a.xy[i].x(), a.xy[i].y());
    pb.emplace_back(b.xy[j].x(), b.xy[j].y());
  }
  cv::Mat mask;
  cv::Mat F;
  try {
    F = cv::findFundamentalMat(pa, pb, cv::USAC_MAGSAC, options.ransac_threshold_px, 0.9999,
                               10000, mask);
  } catch (const cv::Exception& e) {
    geometry.failure = fmt::format("pair failed: fundamental matrix estimation error ({})", e.what());
    return geometry;
  }
  if (F.rows != 3 || F.cols != 3 || mask.empty()) {
    geometry.failure = "pair failed: no fundamental matrix found";
    return geometry;
  }
  std::vector<cv::Point2f> ia, ib;
  for (int k = 0; k < mask.rows * mask.cols; ++k) {
    if (mask.at<uchar>(k)) {
      ia.push_back(pa[k]);
      ib.push_back(pb[k]);
    }
  }
  const int inliers = static_cast<int>(ia.size());
  const double ratio = static_cast<double>(inliers) / geometry.num_matches;
  if (inliers < options.min_inliers) {
    geometry.failure = fmt::format("pair failed: only {} F inliers (need {})", inliers,
                                   options.min_inliers);
    return geometry;
  }
  if (ratio < options.min_inlier_ratio) {
    geometry.failure = fmt::format("pair failed: inlier ratio {:.3f} below {:.3f}", ratio,
                                   options.min_inlier_ratio);
    return geometry;
  }
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) geometry.F(r, c) = F.at<double>(r, c);
  }
  for (int k = 0; k < inliers; ++k) {
    geometry.inliers_a.emplace_back(ia[k].x, ia[k].y);
    geometry.inliers_b.emplace_back(ib[k].x, ib[k].y);
  }
  // A plane (or pure rotation) makes F ill-posed; then H plus a small 2-D
  // residual search is the better model.
  cv::Mat hmask;
  cv::Mat H = cv::findHomography(ia, ib, cv::USAC_MAGSAC, options.ransac_threshold_px, hmask,
                                 10000, 0.9999);
  if (H.rows == 3 && H.cols == 3 && !hmask.empty()) {
    const int h_inliers = cv::countNonZero(hmask);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) geometry.H(r, c) = H.at<double>(r, c);
    }
    geometry.homography_mode = h_inliers > options.homography_inlier_share * inliers;
  }
  return geometry;
}

std::shared_ptr<const SiftFeatures> FeatureCache::Get(const std::string& name,
                                                      const cv::Mat& image,
                                                      const MatchingOptions& options) {
  const std::string key = fmt::format("{}@{}x{}", name, image.cols, image.rows);
  {
    std::lock_guard lock(mutex_);
    auto it = cache_.find(key);
    if (it != cache_.end()) return it->second;
  }
  // Extract outside the lock; two threads may race on one image, which only
  // costs time.
  auto features = std::make_shared<const SiftFeatures>(ExtractSiftFeatures(image, options));
  std::lock_guard lock(mutex_);
  return cache_.emplace(key, features).first->second;
}

}  // namespace densesfm
