#include "densesfm/matching/sampling.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

namespace densesfm {
namespace {

cv::Mat MaxPool(const cv::Mat& m, int radius) {
  cv::Mat out;
  cv::dilate(m, out,
             cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * radius + 1, 2 * radius + 1)),
             cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(-1e30));
  return out;
}

struct Candidate {
  int x, y;
  float certainty;
};

std::vector<Candidate> Candidates(const cv::Mat& certainty, int radius, float threshold) {
  const cv::Mat scores = radius > 0 ? NonMaximumSuppression(certainty, radius) : certainty;
  std::vector<Candidate> out;
  for (int y = 0; y < scores.rows; ++y) {
    const float* row = scores.ptr<float>(y);
    for (int x = 0; x < scores.cols; ++x) {
      if (row[x] > 0.f && row[x] >= threshold) out.push_back({x, y, row[x]});
    }
  }
  return out;
}

}  // namespace

SamplingOptions MakeSamplingOptions(const MatchingOptions& options, const DenseWarp& warp,
                                    float sample_threshold) {
  SamplingOptions out;
  const double pixels = static_cast<double>(warp.original_a.area());
  const int radius = options.EffectiveNmsRadius(pixels);
  // Grid cells per matching-resolution pixel (0.5 for EpiPM).
  const double cells = warp.original_a.width > 0
                           ? warp.grid_a.width * warp.match_pixel_a / warp.original_a.width
                           : 1.0;
  out.nms_radius_grid = radius > 0 ? std::max(1, static_cast<int>(std::lround(radius * cells))) : 0;
  out.certainty_threshold = options.certainty_threshold >= 0
                                ? static_cast<float>(options.certainty_threshold)
                                : sample_threshold;
  out.max_matches = options.max_matches_per_pair;
  out.mutual_check_px = options.mutual_check_px * warp.match_pixel_a;
  return out;
}

cv::Mat NonMaximumSuppression(const cv::Mat& certainty, int radius) {
  CV_Assert(certainty.type() == CV_32F);
  if (radius <= 0) return certainty.clone();
  cv::Mat max_mask = certainty == MaxPool(certainty, radius);  // CV_8U 0/255.
  for (int round = 0; round < 2; ++round) {
    cv::Mat mask_f;
    max_mask.convertTo(mask_f, CV_32F, 1.0 / 255.0);
    const cv::Mat suppressed = MaxPool(mask_f, radius) > 0.f;
    cv::Mat supp_scores = certainty.clone();
    supp_scores.setTo(0.f, suppressed);
    const cv::Mat new_max = supp_scores == MaxPool(supp_scores, radius);
    max_mask |= new_max & ~suppressed;
  }
  cv::Mat out = cv::Mat::zeros(certainty.size(), CV_32F);
  certainty.copyTo(out, max_mask);
  return out;
}

cv::Vec2f SampleWarpBilinear(const cv::Mat& warp, double gx, double gy) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  if (!(gx >= 0 && gy >= 0 && gx <= warp.cols - 1 && gy <= warp.rows - 1)) return {nan, nan};
  const int x0 = std::min(static_cast<int>(gx), std::max(warp.cols - 2, 0));
  const int y0 = std::min(static_cast<int>(gy), std::max(warp.rows - 2, 0));
  const int x1 = std::min(x0 + 1, warp.cols - 1), y1 = std::min(y0 + 1, warp.rows - 1);
  const float fx = static_cast<float>(gx - x0), fy = static_cast<float>(gy - y0);
  const cv::Vec2f a = warp.at<cv::Vec2f>(y0, x0), b = warp.at<cv::Vec2f>(y0, x1);
  const cv::Vec2f c = warp.at<cv::Vec2f>(y1, x0), d = warp.at<cv::Vec2f>(y1, x1);
  // NaN in any corner propagates, so warps next to invalid cells are rejected.
  return (a * (1 - fx) + b * fx) * (1 - fy) + (c * (1 - fx) + d * fx) * fy;
}

std::vector<PointMatch> SampleMatches(const DenseWarp& warp, const SamplingOptions& options) {
  std::vector<PointMatch> matches;
  if (!warp.ok()) return matches;
  const double check_b = options.mutual_check_px * warp.match_pixel_b / warp.match_pixel_a;
  for (int direction = 0; direction < 2; ++direction) {
    const bool ab = direction == 0;
    const cv::Mat& fwd = ab ? warp.warp_ab : warp.warp_ba;
    const cv::Mat& bwd = ab ? warp.warp_ba : warp.warp_ab;
    const cv::Mat& cert = ab ? warp.cert_ab : warp.cert_ba;
    if (fwd.empty() || bwd.empty() || cert.empty()) continue;
    const cv::Size src_grid = ab ? warp.grid_a : warp.grid_b;
    const cv::Size dst_grid = ab ? warp.grid_b : warp.grid_a;
    const cv::Size src_orig = ab ? warp.original_a : warp.original_b;
    const cv::Size dst_orig = ab ? warp.original_b : warp.original_a;
    const double threshold = ab ? options.mutual_check_px : check_b;
    for (const Candidate& c :
         Candidates(cert, options.nms_radius_grid, options.certainty_threshold)) {
      const double sx = (c.x + 0.5) * src_orig.width / src_grid.width;
      const double sy = (c.y + 0.5) * src_orig.height / src_grid.height;
      const cv::Vec2f p = fwd.at<cv::Vec2f>(c.y, c.x);
      if (std::isnan(p[0]) || std::isnan(p[1])) continue;
      // Original px of the other image -> its grid (cell centres at integers).
      const double gx = p[0] * dst_grid.width / dst_orig.width - 0.5;
      const double gy = p[1] * dst_grid.height / dst_orig.height - 0.5;
      const cv::Vec2f back = SampleWarpBilinear(bwd, gx, gy);
      if (std::isnan(back[0]) || std::isnan(back[1])) continue;
      const double ex = back[0] - sx, ey = back[1] - sy;
      if (ex * ex + ey * ey > threshold * threshold) continue;
      const float fsx = static_cast<float>(sx), fsy = static_cast<float>(sy);
      matches.push_back(ab ? PointMatch{fsx, fsy, p[0], p[1], c.certainty}
                           : PointMatch{p[0], p[1], fsx, fsy, c.certainty});
    }
  }
  std::stable_sort(matches.begin(), matches.end(), [](const PointMatch& l, const PointMatch& r) {
    return l.certainty > r.certainty;
  });
  if (options.max_matches > 0 && static_cast<int>(matches.size()) > options.max_matches) {
    matches.resize(options.max_matches);
  }
  return matches;
}

}  // namespace densesfm
