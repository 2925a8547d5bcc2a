#include "densesfm/sfm/track_builder.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <numeric>
#include <unordered_map>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

class UnionFind {
 public:
  explicit UnionFind(size_t n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), 0u); }
  uint32_t Find(uint32_t x) {
    while (parent_[x] != x) {
      parent_[x] = parent_[parent_[x]];  // Path halving.
      x = parent_[x];
    }
    return x;
  }
  // Attaches b's root below a's root.
  void Link(uint32_t root_a, uint32_t root_b) { parent_[root_b] = root_a; }

 private:
  std::vector<uint32_t> parent_;
};

struct Node {
  image_t image_id;
  point2D_t keypoint_idx;
};

struct Edge {
  uint32_t a, b;  // a < b
  uint32_t weight;  // How often the pair was matched (e.g. both directions).
  uint32_t support = 0;  // Common neighbours of a and b (triangles through the edge).
};

bool Disjoint(const std::vector<image_t>& a, const std::vector<image_t>& b) {
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (a[i] == b[j]) return false;
    if (a[i] < b[j]) ++i; else ++j;
  }
  return true;
}

}  // namespace

void TrackBuilderOptions::Check() const {
  DENSESFM_CHECK_OPTION("track builder", min_track_length >= 2);
}

TrackBuilderResult BuildTracks(const TrackBuilderOptions& options, const KeypointMap& keypoints,
                               const std::vector<ImagePairMatches>& pairs) {
  options.Check();
  TrackBuilderResult result;
  std::vector<Node> nodes;
  std::unordered_map<uint64_t, uint32_t> node_of;
  const auto node_index = [&](image_t image_id, point2D_t idx) {
    const uint64_t key = (static_cast<uint64_t>(image_id) << 32) | idx;
    const auto [it, inserted] = node_of.try_emplace(key, static_cast<uint32_t>(nodes.size()));
    if (inserted) nodes.push_back({image_id, idx});
    return it->second;
  };

  std::vector<Edge> edges;
  for (size_t p = 0; p < pairs.size(); ++p) {
    const ImagePairMatches& pair = pairs[p];
    const auto it1 = keypoints.find(pair.image_id1);
    const auto it2 = keypoints.find(pair.image_id2);
    if (it1 == keypoints.end() || it2 == keypoints.end()) {
      ThrowError("track builder: pair {} ({}, {}) refers to an image without keypoints", p,
                 pair.image_id1, pair.image_id2);
    }
    for (const auto& [idx1, idx2] : pair.matches) {
      ++result.num_matches;
      if (idx1 >= it1->second.size() || idx2 >= it2->second.size()) {
        ThrowError("track builder: pair {} ({}, {}) matches keypoint {}-{}, but the images have "
                   "{} and {} keypoints", p, pair.image_id1, pair.image_id2, idx1, idx2,
                   it1->second.size(), it2->second.size());
      }
      if (pair.image_id1 == pair.image_id2) {
        ++result.num_self_matches;
        continue;
      }
      const uint32_t a = node_index(pair.image_id1, idx1);
      const uint32_t b = node_index(pair.image_id2, idx2);
      edges.push_back({std::min(a, b), std::max(a, b), 1});
    }
  }

  // Merge duplicate edges into weights.
  std::sort(edges.begin(), edges.end(),
            [](const Edge& x, const Edge& y) { return x.a != y.a ? x.a < y.a : x.b < y.b; });
  size_t out = 0;
  for (size_t i = 0; i < edges.size(); ++i) {
    if (out > 0 && edges[out - 1].a == edges[i].a && edges[out - 1].b == edges[i].b) {
      ++edges[out - 1].weight;
    } else {
      edges[out++] = edges[i];
    }
  }
  edges.resize(out);

  UnionFind components(nodes.size());
  for (const Edge& e : edges) {
    const uint32_t ra = components.Find(e.a), rb = components.Find(e.b);
    if (ra != rb) components.Link(std::min(ra, rb), std::max(ra, rb));
  }
  std::vector<uint32_t> root(nodes.size());
  for (uint32_t n = 0; n < nodes.size(); ++n) root[n] = components.Find(n);
  std::vector<uint32_t> order(nodes.size());
  std::iota(order.begin(), order.end(), 0u);
  std::stable_sort(order.begin(), order.end(),
                   [&](uint32_t x, uint32_t y) { return root[x] < root[y]; });

  const auto emit = [&](std::vector<uint32_t> members) {
    if (static_cast<int>(members.size()) < options.min_track_length) {
      result.num_dropped_observations += members.size();
      return false;
    }
    Track track;
    track.reserve(members.size());
    for (const uint32_t n : members) {
      const Node& node = nodes[n];
      track.push_back({node.image_id, node.keypoint_idx,
                       keypoints.at(node.image_id)[node.keypoint_idx]});
    }
    std::sort(track.begin(), track.end(), [](const TrackObservation& x, const TrackObservation& y) {
      return x.image_id < y.image_id;
    });
    result.tracks.push_back(std::move(track));
    return true;
  };

  // Edges of conflicting components, found by their root.
  std::unordered_map<uint32_t, std::vector<Edge>> conflict_edges;
  std::vector<std::vector<uint32_t>> conflicting;
  for (size_t begin = 0; begin < order.size();) {
    size_t end = begin;
    while (end < order.size() && root[order[end]] == root[order[begin]]) ++end;
    std::vector<uint32_t> members(order.begin() + static_cast<long>(begin),
                                  order.begin() + static_cast<long>(end));
    begin = end;
    ++result.num_components;
    std::vector<image_t> images;
    for (const uint32_t n : members) images.push_back(nodes[n].image_id);
    std::sort(images.begin(), images.end());
    if (std::adjacent_find(images.begin(), images.end()) == images.end()) {
      emit(std::move(members));
    } else {
      ++result.num_conflicting_components;
      conflict_edges[root[members[0]]];
      conflicting.push_back(std::move(members));
    }
  }
  if (conflicting.empty()) return result;

  // Split each conflicting component greedily: strongest edges first (most
  // often matched, then confirmed by the most triangles: a wrong match
  // between two tracks closes none), joining two groups only when they
  // share no image. This keeps the well-supported core of each track.
  for (const Edge& e : edges) {
    const auto it = conflict_edges.find(root[e.a]);
    if (it != conflict_edges.end()) it->second.push_back(e);
  }
  UnionFind groups(nodes.size());
  std::unordered_map<uint32_t, std::vector<image_t>> group_images;
  for (auto& members : conflicting) {
    std::vector<Edge>& component_edges = conflict_edges.at(root[members[0]]);
    std::unordered_map<uint32_t, std::vector<uint32_t>> neighbours;
    for (const Edge& e : component_edges) {
      neighbours[e.a].push_back(e.b);
      neighbours[e.b].push_back(e.a);
    }
    for (auto& [n, list] : neighbours) std::sort(list.begin(), list.end());
    for (Edge& e : component_edges) {
      const std::vector<uint32_t>& na = neighbours.at(e.a);
      const std::vector<uint32_t>& nb = neighbours.at(e.b);
      size_t i = 0, j = 0;
      while (i < na.size() && j < nb.size()) {
        if (na[i] == nb[j]) {
          ++e.support;
          ++i;
          ++j;
        } else if (na[i] < nb[j]) {
          ++i;
        } else {
          ++j;
        }
      }
    }
    std::sort(component_edges.begin(), component_edges.end(), [](const Edge& x, const Edge& y) {
      if (x.weight != y.weight) return x.weight > y.weight;
      if (x.support != y.support) return x.support > y.support;
      return x.a != y.a ? x.a < y.a : x.b < y.b;
    });
    for (const uint32_t n : members) group_images[n] = {nodes[n].image_id};
    for (const Edge& e : component_edges) {
      const uint32_t ra = groups.Find(e.a), rb = groups.Find(e.b);
      if (ra == rb) continue;
      std::vector<image_t>& ia = group_images.at(ra);
      std::vector<image_t>& ib = group_images.at(rb);
      if (!Disjoint(ia, ib)) continue;
      std::vector<image_t> merged;
      merged.reserve(ia.size() + ib.size());
      std::merge(ia.begin(), ia.end(), ib.begin(), ib.end(), std::back_inserter(merged));
      groups.Link(ra, rb);
      ia = std::move(merged);
      group_images.erase(rb);
    }
    std::map<uint32_t, std::vector<uint32_t>> split;
    for (const uint32_t n : members) split[groups.Find(n)].push_back(n);
    for (auto& [group_root, group] : split) {
      if (emit(std::move(group))) ++result.num_tracks_from_splits;
    }
    for (const auto& [group_root, group] : split) group_images.erase(group_root);
  }
  return result;
}

TrackBuilderResult BuildTracksFromCoordinates(
    const TrackBuilderOptions& options, const std::vector<ImagePairCoordinateMatches>& pairs) {
  options.Check();
  KeypointMap keypoints;
  struct KeyHash {
    size_t operator()(const std::pair<uint64_t, uint64_t>& k) const {
      return std::hash<uint64_t>()(k.first * 0x9E3779B97F4A7C15ull ^ k.second);
    }
  };
  std::map<image_t, std::unordered_map<std::pair<uint64_t, uint64_t>, point2D_t, KeyHash>> index;
  const auto keypoint_index = [&](image_t image_id, const Eigen::Vector2d& xy) {
    // +0.0 maps -0.0 onto 0.0 so equal coordinates have equal bits.
    const std::pair<uint64_t, uint64_t> key(std::bit_cast<uint64_t>(xy.x() + 0.0),
                                            std::bit_cast<uint64_t>(xy.y() + 0.0));
    std::vector<Eigen::Vector2d>& list = keypoints[image_id];
    const auto [it, inserted] =
        index[image_id].try_emplace(key, static_cast<point2D_t>(list.size()));
    if (inserted) list.push_back(xy);
    return it->second;
  };
  std::vector<ImagePairMatches> indexed(pairs.size());
  for (size_t p = 0; p < pairs.size(); ++p) {
    const ImagePairCoordinateMatches& pair = pairs[p];
    indexed[p].image_id1 = pair.image_id1;
    indexed[p].image_id2 = pair.image_id2;
    indexed[p].matches.reserve(pair.matches.size());
    for (size_t m = 0; m < pair.matches.size(); ++m) {
      const CoordinateMatch& match = pair.matches[m];
      if (!match.xy1.allFinite() || !match.xy2.allFinite()) {
        ThrowError("track builder: pair {} ({}, {}) match {} has non-finite coordinates", p,
                   pair.image_id1, pair.image_id2, m);
      }
      indexed[p].matches.emplace_back(keypoint_index(pair.image_id1, match.xy1),
                                      keypoint_index(pair.image_id2, match.xy2));
    }
  }
  TrackBuilderResult result = BuildTracks(options, keypoints, indexed);
  result.keypoints = std::move(keypoints);
  return result;
}

}  // namespace densesfm
