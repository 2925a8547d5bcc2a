#include "densesfm/eval/match_precision.h"

#include <algorithm>
#include <cmath>

namespace densesfm {
namespace {

double ViewAngleDeg(const Image& a, const Image& b) {
  const Eigen::Vector3d za = a.cam_from_world.rotation.inverse() * Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d zb = b.cam_from_world.rotation.inverse() * Eigen::Vector3d::UnitZ();
  return std::acos(std::clamp(za.dot(zb), -1.0, 1.0)) * 180.0 / M_PI;
}

}  // namespace

size_t MatchPrecisionSummary::NumPairsBelow(double precision) const {
  return static_cast<size_t>(std::count_if(
      pairs.begin(), pairs.end(), [&](const auto& pair) { return pair.precision < precision; }));
}

MatchPrecisionSummary EvaluateMatchPrecision(const Reconstruction& gt,
                                             std::span<const PairMatches> pairs,
                                             double max_sampson_px) {
  MatchPrecisionSummary summary;
  summary.max_sampson_px = max_sampson_px;
  for (const PairMatches& pair : pairs) {
    if (!pair.ok()) {
      ++summary.num_failed;
      continue;
    }
    const Image* a = gt.FindImageWithName(pair.name_a);
    const Image* b = gt.FindImageWithName(pair.name_b);
    if (a == nullptr || b == nullptr) {
      ++summary.num_without_gt;
      continue;
    }
    const Camera& camera_a = gt.CameraOf(*a);
    const Camera& camera_b = gt.CameraOf(*b);
    const Eigen::Matrix3d F = FundamentalMatrix(camera_a, *a, camera_b, *b);
    PairMatchPrecision result;
    result.name_a = pair.name_a;
    result.name_b = pair.name_b;
    result.num_matches = pair.matches.size();
    result.view_angle_deg = ViewAngleDeg(*a, *b);
    std::vector<double> distances;
    distances.reserve(pair.matches.size());
    for (const PointMatch& m : pair.matches) {
      const double d = SampsonDistance(F, UndistortedPixel(camera_a, Eigen::Vector2d(m.xa, m.ya)),
                                       UndistortedPixel(camera_b, Eigen::Vector2d(m.xb, m.yb)));
      distances.push_back(d);
      result.num_correct += d <= max_sampson_px ? 1 : 0;
    }
    if (!distances.empty()) {
      const auto middle = distances.begin() + static_cast<std::ptrdiff_t>(distances.size() / 2);
      std::nth_element(distances.begin(), middle, distances.end());
      result.median_sampson_px = *middle;
      result.precision =
          static_cast<double>(result.num_correct) / static_cast<double>(result.num_matches);
    }
    summary.num_matches += result.num_matches;
    summary.num_correct += result.num_correct;
    summary.pairs.push_back(std::move(result));
  }
  return summary;
}

}  // namespace densesfm
