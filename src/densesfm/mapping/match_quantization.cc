#include "densesfm/mapping/match_quantization.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>

namespace densesfm {
namespace {

struct KeypointIndex {
  std::unordered_map<uint64_t, uint32_t> by_pixel;
  std::vector<Eigen::Vector2f> keypoints;

  uint32_t Insert(const Eigen::Vector2f& xy) {
    // Deduplicate by the integer original-pixel cell of the snapped point.
    const auto ix = static_cast<int64_t>(std::floor(xy.x()));
    const auto iy = static_cast<int64_t>(std::floor(xy.y()));
    const uint64_t key = (static_cast<uint64_t>(ix + (1 << 30)) << 32) ^
                         static_cast<uint64_t>(iy + (1 << 30));
    const auto [it, inserted] = by_pixel.emplace(key, static_cast<uint32_t>(keypoints.size()));
    if (inserted) keypoints.push_back(xy);
    return it->second;
  }
};

Eigen::Vector2f Snap(const Eigen::Vector2d& xy, double step) {
  if (step <= 0) return xy.cast<float>();
  return Eigen::Vector2f(static_cast<float>(std::round(xy.x() / step) * step),
                         static_cast<float>(std::round(xy.y() / step) * step));
}

}  // namespace

QuantizedMatches QuantizeMatches(const std::vector<ImagePairCoordinateMatches>& pairs,
                                 const std::map<image_t, double>& scale, double radius) {
  std::map<image_t, KeypointIndex> indices;
  QuantizedMatches result;
  result.matches.resize(pairs.size());
  const auto step_of = [&](image_t id) {
    const auto it = scale.find(id);
    return radius * (it == scale.end() ? 1.0 : it->second);
  };
  for (size_t p = 0; p < pairs.size(); ++p) {
    const ImagePairCoordinateMatches& pair = pairs[p];
    const double step1 = step_of(pair.image_id1), step2 = step_of(pair.image_id2);
    KeypointIndex& index1 = indices[pair.image_id1];
    KeypointIndex& index2 = indices[pair.image_id2];
    auto& out = result.matches[p];
    out.reserve(pair.matches.size());
    for (const CoordinateMatch& m : pair.matches) {
      out.emplace_back(index1.Insert(Snap(m.xy1, step1)), index2.Insert(Snap(m.xy2, step2)));
    }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
  }
  for (auto& [id, index] : indices) result.keypoints[id] = std::move(index.keypoints);
  return result;
}

}  // namespace densesfm
