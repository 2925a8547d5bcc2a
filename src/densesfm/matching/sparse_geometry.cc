#include "densesfm/matching/sparse_geometry.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "densesfm/matching/descriptor_dots.h"

namespace densesfm {
namespace {

cv::Mat ToGrey(const cv::Mat& image) {
  if (image.channels() == 1) return image;
  cv::Mat grey;
  cv::cvtColor(image, grey, image.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
  return grey;
}

constexpr int kDim = 128;
// Blocks of the dot-product matrix: 512 x 1024 floats (2 MB) stay in cache
// while they are scanned, whatever the feature counts.
constexpr int kRowBlock = 512;
constexpr int kColumnBlock = 1024;

}  // namespace

void ToRootSift(cv::Mat* descriptors) {
  // Arandjelovic & Zisserman 2012: L1-normalise, then square root, so L2
  // distance approximates the Hellinger kernel.
  descriptors->convertTo(*descriptors, CV_32F);
  for (int r = 0; r < descriptors->rows; ++r) {
    float* row = descriptors->ptr<float>(r);
    double l1 = 0;
    for (int c = 0; c < descriptors->cols; ++c) l1 += std::abs(row[c]);
    const float inv = l1 > 0 ? static_cast<float>(1.0 / l1) : 0.f;
    for (int c = 0; c < descriptors->cols; ++c) row[c] = std::sqrt(std::abs(row[c]) * inv);
  }
}

SiftFeatures ExtractSiftFeatures(const cv::Mat& image, const MatchingOptions& options,
                                 int max_features) {
  SiftFeatures features;
  features.image_size = image.size();
  if (image.empty()) return features;
  const int n = max_features > 0 ? max_features : options.sift_max_features;
  const cv::Mat grey = ToGrey(image);
  std::vector<cv::KeyPoint> keypoints;
  cv::Mat descriptors;
  double threshold = options.sift_contrast_threshold;
  cv::SIFT::create(n, 3, threshold)->detectAndCompute(grey, cv::noArray(), keypoints, descriptors);
  // Weak texture (plaster, matte ceramic): the default threshold leaves a few
  // hundred keypoints; one retry at a much lower threshold recovers the
  // low-contrast ones. OpenCV keeps the strongest n, so a rich image that
  // reaches the cap is never affected.
  const int wanted = std::min(options.sift_min_keypoints, n / 2);
  if (static_cast<int>(keypoints.size()) < wanted &&
      options.sift_fallback_contrast_threshold < threshold) {
    threshold = options.sift_fallback_contrast_threshold;
    keypoints.clear();
    descriptors.release();
    cv::SIFT::create(n, 3, threshold)
        ->detectAndCompute(grey, cv::noArray(), keypoints, descriptors);
  }
  features.contrast_threshold = threshold;
  // OpenCV may return slightly more than requested on response ties.
  features.xy.reserve(keypoints.size());
  for (const cv::KeyPoint& kp : keypoints) {
    features.xy.emplace_back(kp.pt.x + 0.5f, kp.pt.y + 0.5f);
  }
  ToRootSift(&descriptors);
  features.descriptors = descriptors;
  return features;
}

std::vector<std::pair<int, int>> MatchSiftFeatures(const SiftFeatures& a, const SiftFeatures& b,
                                                   double ratio) {
  std::vector<std::pair<int, int>> matches;
  if (a.descriptors.rows < 2 || b.descriptors.rows < 2) return matches;
  CV_Assert(a.descriptors.cols == kDim && b.descriptors.cols == kDim &&
            a.descriptors.type() == CV_32F && b.descriptors.type() == CV_32F);
  // RootSIFT rows have unit L2 norm, so |x - y|^2 = 2 - 2 x.y: one pass of
  // dot products gives A's two nearest neighbours and B's nearest (for the
  // mutual check) at once, instead of two brute-force searches.
  const int na = a.descriptors.rows, nb = b.descriptors.rows;
  // Continuous already after convertTo; clone() only for a caller's ROI.
  const cv::Mat da = a.descriptors.isContinuous() ? a.descriptors : a.descriptors.clone();
  const cv::Mat db = b.descriptors.isContinuous() ? b.descriptors : b.descriptors.clone();
  const float* pa = da.ptr<float>();
  const float* pb = db.ptr<float>();
  const float kLow = -std::numeric_limits<float>::infinity();
  std::vector<float> best1(na, kLow), best2(na, kLow), col_best(nb, kLow);
  std::vector<int> arg1(na, -1), col_arg(nb, -1);
  std::vector<float> dots(static_cast<size_t>(kRowBlock) * kColumnBlock);
  for (int j0 = 0; j0 < nb; j0 += kColumnBlock) {
    const int cols = std::min(kColumnBlock, nb - j0);
    for (int i0 = 0; i0 < na; i0 += kRowBlock) {
      const int rows = std::min(kRowBlock, na - i0);
      descriptor_dots::Dots(pa + static_cast<size_t>(i0) * kDim, rows,
                            pb + static_cast<size_t>(j0) * kDim, cols, kDim, dots.data());
      for (int r = 0; r < rows; ++r) {
        const float* row = dots.data() + static_cast<size_t>(r) * cols;
        const int i = i0 + r;
        float b1 = best1[i], b2 = best2[i];
        int a1 = arg1[i];
        for (int c = 0; c < cols; ++c) {
          const float v = row[c];
          if (v > b2) {
            if (v > b1) {
              b2 = b1;
              b1 = v;
              a1 = j0 + c;
            } else {
              b2 = v;
            }
          }
        }
        best1[i] = b1;
        best2[i] = b2;
        arg1[i] = a1;
        float* column_best = col_best.data() + j0;
        int* column_arg = col_arg.data() + j0;
        for (int c = 0; c < cols; ++c) {
          const bool better = row[c] > column_best[c];
          column_best[c] = better ? row[c] : column_best[c];
          column_arg[c] = better ? i : column_arg[c];
        }
      }
    }
  }
  const double ratio2 = ratio * ratio;
  for (int i = 0; i < na; ++i) {
    const int j = arg1[i];
    if (j < 0 || col_arg[j] != i) continue;
    const double d1 = std::max(0.0, 2.0 - 2.0 * best1[i]);
    const double d2 = std::max(0.0, 2.0 - 2.0 * best2[i]);
    if (d1 > ratio2 * d2) continue;
    matches.emplace_back(i, j);
  }
  return matches;
}

namespace {

struct FitResult {
  Eigen::Matrix3d F = Eigen::Matrix3d::Zero();
  std::vector<cv::Point2f> ia, ib;
  std::string failure;
};

FitResult FitFundamental(const std::vector<cv::Point2f>& pa, const std::vector<cv::Point2f>& pb,
                         double threshold) {
  FitResult fit;
  cv::Mat mask, F;
  try {
    F = cv::findFundamentalMat(pa, pb, cv::USAC_MAGSAC, threshold, 0.9999, 10000, mask);
  } catch (const cv::Exception& e) {
    fit.failure = fmt::format("pair failed: fundamental matrix estimation error ({})", e.what());
    return fit;
  }
  if (F.rows != 3 || F.cols != 3 || mask.empty()) {
    fit.failure = "pair failed: no fundamental matrix found";
    return fit;
  }
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) fit.F(r, c) = F.at<double>(r, c);
  }
  for (int k = 0; k < mask.rows * mask.cols; ++k) {
    if (mask.at<uchar>(k)) {
      fit.ia.push_back(pa[k]);
      fit.ib.push_back(pb[k]);
    }
  }
  return fit;
}

double HullShare(const std::vector<cv::Point2f>& points, cv::Size size) {
  if (points.size() < 3 || size.area() == 0) return 0;
  std::vector<cv::Point2f> hull;
  cv::convexHull(points, hull);
  return cv::contourArea(hull) / size.area();
}

}  // namespace

TwoViewGeometry VerifyCorrespondences(const std::vector<Eigen::Vector2f>& xa,
                                      const std::vector<Eigen::Vector2f>& xb, cv::Size size_a,
                                      cv::Size size_b, double ransac_threshold_px,
                                      const MatchingOptions& options) {
  TwoViewGeometry geometry;
  geometry.num_matches = static_cast<int>(xa.size());
  if (geometry.num_matches < options.min_inliers) {
    geometry.failure = fmt::format("pair failed: only {} matches (need {})", geometry.num_matches,
                                   options.min_inliers);
    return geometry;
  }
  std::vector<cv::Point2f> pa, pb;
  for (size_t k = 0; k < xa.size(); ++k) {
    pa.emplace_back(xa[k].x(), xa[k].y());
    pb.emplace_back(xb[k].x(), xb[k].y());
  }
  const FitResult fit = FitFundamental(pa, pb, ransac_threshold_px);
  if (!fit.failure.empty()) {
    geometry.failure = fit.failure;
    return geometry;
  }
  const int inliers = static_cast<int>(fit.ia.size());
  geometry.num_inliers = inliers;
  const double ratio = static_cast<double>(inliers) / geometry.num_matches;
  // Measured on every pair of the texture-poor Middlebury rings: below ~30
  // inliers most F are wrong (consistent but wrong matches on repeated or
  // featureless structure), so a bare count is kept as the first gate.
  if (inliers < options.min_inliers) {
    geometry.failure =
        fmt::format("pair failed: only {} F inliers (need {})", inliers, options.min_inliers);
    return geometry;
  }
  if (ratio < options.min_inlier_ratio) {
    geometry.failure = fmt::format("pair failed: inlier ratio {:.3f} below {:.3f}", ratio,
                                   options.min_inlier_ratio);
    return geometry;
  }
  geometry.hull_share = std::min(HullShare(fit.ia, size_a), HullShare(fit.ib, size_b));
  if (geometry.hull_share < options.min_inlier_hull_share) {
    geometry.failure =
        fmt::format("pair failed: {} F inliers cover only {:.2f} % of the image (degenerate)",
                    inliers, 100 * geometry.hull_share);
    return geometry;
  }
  geometry.F = fit.F;
  for (size_t k = 0; k < fit.ia.size(); ++k) {
    geometry.inliers_a.emplace_back(fit.ia[k].x, fit.ia[k].y);
    geometry.inliers_b.emplace_back(fit.ib[k].x, fit.ib[k].y);
  }
  // A plane (or pure rotation) makes F ill-posed; then H plus a small 2-D
  // residual search is the better model.
  cv::Mat hmask;
  cv::Mat H = cv::findHomography(fit.ia, fit.ib, cv::USAC_MAGSAC, ransac_threshold_px, hmask, 10000,
                                 0.9999);
  if (H.rows == 3 && H.cols == 3 && !hmask.empty()) {
    const int h_inliers = cv::countNonZero(hmask);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) geometry.H(r, c) = H.at<double>(r, c);
    }
    geometry.homography_mode =
        h_inliers > options.homography_inlier_share * static_cast<double>(fit.ia.size());
  }
  return geometry;
}

TwoViewGeometry EstimateTwoViewGeometry(const SiftFeatures& a, const SiftFeatures& b,
                                        const MatchingOptions& options) {
  const auto matches = MatchSiftFeatures(a, b, options.sift_ratio);
  if (static_cast<int>(matches.size()) < options.min_inliers) {
    TwoViewGeometry geometry;
    geometry.num_matches = static_cast<int>(matches.size());
    geometry.failure = fmt::format("pair failed: only {} SIFT matches (need {})",
                                   geometry.num_matches, options.min_inliers);
    return geometry;
  }
  std::vector<Eigen::Vector2f> xa, xb;
  for (const auto& [i, j] : matches) {
    xa.push_back(a.xy[i]);
    xb.push_back(b.xy[j]);
  }
  return VerifyCorrespondences(xa, xb, a.image_size, b.image_size, options.ransac_threshold_px,
                               options);
}

std::shared_ptr<const SiftFeatures> FeatureCache::Get(const std::string& name, const cv::Mat& image,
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
