#include "densesfm/matching/coarse_matcher.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/format.h>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "densesfm/matching/descriptor_dots.h"

namespace densesfm {
namespace {

constexpr int kGridDim = 128;
// A rows of the correlation handled at once: 64 x (rotations x B cells)
// floats, a few MB.
constexpr int kGridRowBlock = 64;

cv::Mat ToGrey8(const cv::Mat& image) {
  cv::Mat grey = image;
  if (image.channels() == 3) cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  if (image.channels() == 4) cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY);
  if (grey.depth() != CV_8U) grey.convertTo(grey, CV_8U, grey.depth() == CV_16U ? 1.0 / 257 : 1);
  return grey;
}

}  // namespace

GridFeatures ExtractGridFeatures(const cv::Mat& image, const MatchingOptions& options) {
  GridFeatures features;
  features.image_size = image.size();
  if (image.empty()) return features;
  const cv::Mat grey = ToGrey8(image);
  const int stride = options.coarse_grid_stride;
  // Texture gate: grey-level standard deviation over a window of two strides,
  // so cells of flat background (or sky) take no part in the correlation.
  cv::Mat f, mean, sq;
  grey.convertTo(f, CV_32F);
  const cv::Size window(2 * stride + 1, 2 * stride + 1);
  cv::boxFilter(f, mean, CV_32F, window);
  cv::boxFilter(f.mul(f), sq, CV_32F, window);
  std::vector<cv::Point2f> centres;
  for (int y = stride / 2; y < grey.rows; y += stride) {
    for (int x = stride / 2; x < grey.cols; x += stride) {
      const float m = mean.at<float>(y, x);
      const float sigma = std::sqrt(std::max(sq.at<float>(y, x) - m * m, 0.f));
      if (sigma >= options.coarse_min_texture) centres.emplace_back(x, y);
    }
  }
  const int rotations = options.coarse_rotations;
  std::vector<cv::KeyPoint> keypoints;
  keypoints.reserve(centres.size() * rotations);
  for (int k = 0; k < rotations; ++k) {
    const float angle = 360.f * k / rotations;
    for (const cv::Point2f& c : centres) {
      keypoints.emplace_back(c, static_cast<float>(options.coarse_descriptor_size), angle);
    }
  }
  if (centres.empty()) return features;
  cv::Mat descriptors;
  // One call describes every rotation on one scale space; provided keypoints
  // keep their angle and octave 0, so none is dropped or re-oriented.
  cv::SIFT::create()->compute(grey, keypoints, descriptors);
  if (keypoints.size() != centres.size() * rotations) return features;
  ToRootSift(&descriptors);
  const int n = static_cast<int>(centres.size());
  for (const cv::Point2f& c : centres) features.xy.emplace_back(c.x + 0.5f, c.y + 0.5f);
  for (int k = 0; k < rotations; ++k) {
    features.descriptors.push_back(descriptors.rowRange(k * n, (k + 1) * n).clone());
  }
  return features;
}

std::vector<CoarseMatch> MatchGridFeatures(const GridFeatures& a, const GridFeatures& b,
                                           double ratio) {
  std::vector<CoarseMatch> matches;
  const int na = static_cast<int>(a.xy.size()), nb = static_cast<int>(b.xy.size());
  if (na < 2 || nb < 2 || a.descriptors.empty() || b.descriptors.empty()) return matches;
  const int rotations = static_cast<int>(b.descriptors.size());
  // B's rotations stacked: row k * nb + j is cell j described at rotation k.
  cv::Mat stacked;
  cv::vconcat(b.descriptors, stacked);
  const cv::Mat& da = a.descriptors[0];
  const int cols = stacked.rows;
  const float kLow = -std::numeric_limits<float>::infinity();
  std::vector<float> best1(na, kLow), best2(na, kLow), col_best(nb, kLow);
  std::vector<int> arg1(na, -1), arg_rotation(na, 0), col_arg(nb, -1);
  std::vector<float> dots(static_cast<size_t>(kGridRowBlock) * cols);
  std::vector<float> cell_best(nb);
  std::vector<int> cell_rotation(nb);
  for (int i0 = 0; i0 < na; i0 += kGridRowBlock) {
    const int rows = std::min(kGridRowBlock, na - i0);
    descriptor_dots::Dots(da.ptr<float>(i0), rows, stacked.ptr<float>(), cols, kGridDim,
                          dots.data());
    for (int r = 0; r < rows; ++r) {
      const float* row = dots.data() + static_cast<size_t>(r) * cols;
      // A cell of B at its best rotation: the ratio test compares cells, not
      // the same cell at neighbouring rotations.
      std::copy(row, row + nb, cell_best.begin());
      std::fill(cell_rotation.begin(), cell_rotation.end(), 0);
      for (int k = 1; k < rotations; ++k) {
        const float* rot = row + static_cast<size_t>(k) * nb;
        for (int j = 0; j < nb; ++j) {
          if (rot[j] > cell_best[j]) {
            cell_best[j] = rot[j];
            cell_rotation[j] = k;
          }
        }
      }
      const int i = i0 + r;
      float b1 = kLow, b2 = kLow;
      int a1 = -1;
      for (int j = 0; j < nb; ++j) {
        const float v = cell_best[j];
        if (v > b2) {
          if (v > b1) {
            b2 = b1;
            b1 = v;
            a1 = j;
          } else {
            b2 = v;
          }
        }
        if (v > col_best[j]) {
          col_best[j] = v;
          col_arg[j] = i;
        }
      }
      best1[i] = b1;
      best2[i] = b2;
      arg1[i] = a1;
      arg_rotation[i] = a1 >= 0 ? cell_rotation[a1] : 0;
    }
  }
  const double ratio2 = ratio * ratio;
  for (int i = 0; i < na; ++i) {
    const int j = arg1[i];
    if (j < 0 || col_arg[j] != i) continue;
    const double d1 = std::max(0.0, 2.0 - 2.0 * best1[i]);
    const double d2 = std::max(0.0, 2.0 - 2.0 * best2[i]);
    if (d1 > ratio2 * d2) continue;
    matches.push_back({i, j, arg_rotation[i]});
  }
  return matches;
}

TwoViewGeometry EstimateCoarseGeometry(const GridFeatures& a, const GridFeatures& b,
                                       const MatchingOptions& options) {
  const std::vector<CoarseMatch> matches = MatchGridFeatures(a, b, options.coarse_ratio);
  // The views differ by one in-plane rotation, up to perspective: keep the
  // matches within one rotation step of the most frequent one.
  const int rotations = std::max<int>(1, static_cast<int>(b.descriptors.size()));
  std::vector<int> histogram(rotations, 0);
  for (const CoarseMatch& m : matches) ++histogram[m.rotation];
  const int mode =
      static_cast<int>(std::max_element(histogram.begin(), histogram.end()) - histogram.begin());
  std::vector<Eigen::Vector2f> xa, xb;
  for (const CoarseMatch& m : matches) {
    const int step = std::abs(m.rotation - mode);
    if (std::min(step, rotations - step) > 1) continue;
    xa.push_back(a.xy[m.index_a]);
    xb.push_back(b.xy[m.index_b]);
  }
  return VerifyCorrespondences(xa, xb, a.image_size, b.image_size,
                               options.coarse_ransac_threshold_px, options);
}

std::shared_ptr<const GridFeatures> GridFeatureCache::Get(const std::string& name,
                                                          const cv::Mat& image,
                                                          const MatchingOptions& options) {
  const std::string key = fmt::format("{}@{}x{}", name, image.cols, image.rows);
  {
    std::lock_guard lock(mutex_);
    auto it = cache_.find(key);
    if (it != cache_.end()) return it->second;
  }
  auto features = std::make_shared<const GridFeatures>(ExtractGridFeatures(image, options));
  std::lock_guard lock(mutex_);
  return cache_.emplace(key, features).first->second;
}

}  // namespace densesfm
