#include "densesfm/mapping/match_quantization.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>
#include <unordered_set>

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
    const uint64_t key =
        (static_cast<uint64_t>(ix + (1 << 30)) << 32) ^ static_cast<uint64_t>(iy + (1 << 30));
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

// Sorted quantized matches (with repeats) -> one partner per keypoint on each
// side. Two keypoints can share a cell in one image and not in the other, so a
// cell can collect several partners in the same image; COLMAP keeps only one
// per image, whichever it reads first. Here the cell pair most raw matches
// vote for wins (ties: lower indices), greedily by vote.
void KeepOneToOne(std::vector<std::pair<uint32_t, uint32_t>>* matches) {
  struct Vote {
    uint32_t count, keypoint1, keypoint2;
  };
  std::vector<Vote> votes;
  for (size_t i = 0; i < matches->size();) {
    size_t j = i;
    while (j < matches->size() && (*matches)[j] == (*matches)[i]) ++j;
    votes.push_back({static_cast<uint32_t>(j - i), (*matches)[i].first, (*matches)[i].second});
    i = j;
  }
  std::stable_sort(votes.begin(), votes.end(),
                   [](const Vote& a, const Vote& b) { return a.count > b.count; });
  std::unordered_set<uint32_t> taken1, taken2;
  matches->clear();
  for (const Vote& vote : votes) {
    if (taken1.contains(vote.keypoint1) || taken2.contains(vote.keypoint2)) continue;
    taken1.insert(vote.keypoint1);
    taken2.insert(vote.keypoint2);
    matches->emplace_back(vote.keypoint1, vote.keypoint2);
  }
  std::sort(matches->begin(), matches->end());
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
    KeepOneToOne(&out);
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

// Uniform in [0, 1), fixed per (image, keypoint).
double KeypointDraw(image_t image_id, uint32_t keypoint) {
  const uint64_t key = (static_cast<uint64_t>(image_id) << 32) | keypoint;
  return static_cast<double>(SplitMix64(key) >> 11) * 0x1.0p-53;
}

}  // namespace

size_t CapMatchesPerPair(const std::vector<ImagePairCoordinateMatches>& pairs, size_t max_per_pair,
                         QuantizedMatches* quantized) {
  if (quantized == nullptr || pairs.size() != quantized->matches.size()) {
    ThrowError("match cap: {} pairs for {} match lists", pairs.size(),
               quantized == nullptr ? 0 : quantized->matches.size());
  }
  if (max_per_pair == 0) return 0;
  size_t removed = 0;
  for (size_t p = 0; p < pairs.size(); ++p) {
    auto& matches = quantized->matches[p];
    if (matches.size() <= max_per_pair) continue;
    // Both keypoints must pass: keep fraction t^2 = max_per_pair / matches.
    const double threshold =
        std::sqrt(static_cast<double>(max_per_pair) / static_cast<double>(matches.size()));
    const size_t before = matches.size();
    std::erase_if(matches, [&](const std::pair<uint32_t, uint32_t>& m) {
      return KeypointDraw(pairs[p].image_id1, m.first) >= threshold ||
             KeypointDraw(pairs[p].image_id2, m.second) >= threshold;
    });
    removed += before - matches.size();
  }
  return removed;
}

}  // namespace densesfm
