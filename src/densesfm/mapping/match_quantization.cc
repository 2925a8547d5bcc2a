#include "densesfm/mapping/match_quantization.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <unordered_map>

#include "densesfm/util/error.h"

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

namespace {

uint64_t SplitMix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

struct DisjointSets {
  std::vector<uint64_t> parent;
  explicit DisjointSets(size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  uint64_t Find(uint64_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  // The smaller id becomes the root, so roots do not depend on merge order.
  void Union(uint64_t a, uint64_t b) {
    a = Find(a);
    b = Find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);
  }
};

}  // namespace

size_t CapMatchesPerPair(const std::vector<ImagePairCoordinateMatches>& pairs,
                         size_t max_per_pair, QuantizedMatches* quantized) {
  if (quantized == nullptr || pairs.size() != quantized->matches.size()) {
    ThrowError("match cap: {} pairs for {} match lists", pairs.size(),
               quantized == nullptr ? 0 : quantized->matches.size());
  }
  if (max_per_pair == 0) return 0;
  // Node id of keypoint k of an image: offset of the image + k.
  std::map<image_t, uint64_t> offset;
  uint64_t num_nodes = 0;
  for (const auto& [image_id, keypoints] : quantized->keypoints) {
    offset[image_id] = num_nodes;
    num_nodes += keypoints.size();
  }
  const auto node = [&](image_t image_id, uint32_t keypoint) {
    return offset.at(image_id) + keypoint;
  };
  DisjointSets tracks(num_nodes);
  for (size_t p = 0; p < pairs.size(); ++p) {
    for (const auto& [k1, k2] : quantized->matches[p]) {
      tracks.Union(node(pairs[p].image_id1, k1), node(pairs[p].image_id2, k2));
    }
  }
  std::unordered_map<uint64_t, double> keep_fraction;  // Per track root.
  for (size_t p = 0; p < pairs.size(); ++p) {
    const size_t count = quantized->matches[p].size();
    const double fraction =
        count <= max_per_pair ? 1.0 : static_cast<double>(max_per_pair) / static_cast<double>(count);
    for (const auto& [k1, k2] : quantized->matches[p]) {
      double& keep = keep_fraction[tracks.Find(node(pairs[p].image_id1, k1))];
      keep = std::max(keep, fraction);
    }
  }
  size_t removed = 0;
  for (size_t p = 0; p < pairs.size(); ++p) {
    auto& matches = quantized->matches[p];
    const size_t before = matches.size();
    std::erase_if(matches, [&](const std::pair<uint32_t, uint32_t>& m) {
      const uint64_t root = tracks.Find(node(pairs[p].image_id1, m.first));
      const double draw = static_cast<double>(SplitMix64(root) >> 11) * 0x1.0p-53;  // [0, 1)
      return draw >= keep_fraction.at(root);
    });
    removed += before - matches.size();
  }
  return removed;
}

}  // namespace densesfm
