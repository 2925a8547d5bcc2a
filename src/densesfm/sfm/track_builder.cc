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
  uint32_t a, b;         // a < b
  uint32_t weight;       // How often the pair was matched (e.g. both directions).
  uint32_t support = 0;  // Common neighbours of a and b (triangles through the edge).
};

bool Disjoint(const std::vector<image_t>& a, const std::vector<image_t>& b) {
  size_t i = 0, j = 0;
  while (i < a.size() && j < b.size()) {
    if (a[i] == b[j]) return false;
    if (a[i] < b[j])
      ++i;
    else
      ++j;
  }
  return true;
}

// The match graph: a node per matched keypoint, an edge per matched pair of
// nodes (sorted by (a, b), duplicates merged into weights).
struct MatchGraph {
  std::vector<Node> nodes;
  std::vector<Edge> edges;
};

void MergeDuplicateEdges(std::vector<Edge>* edges) {
  std::sort(edges->begin(), edges->end(),
            [](const Edge& x, const Edge& y) { return x.a != y.a ? x.a < y.a : x.b < y.b; });
  size_t out = 0;
  for (size_t i = 0; i < edges->size(); ++i) {
    Edge& e = (*edges)[i];
    if (out > 0 && (*edges)[out - 1].a == e.a && (*edges)[out - 1].b == e.b) {
      ++(*edges)[out - 1].weight;
    } else {
      (*edges)[out++] = e;
    }
  }
  edges->resize(out);
}

MatchGraph BuildMatchGraph(const KeypointMap& keypoints, const std::vector<ImagePairMatches>& pairs,
                           TrackBuilderResult* result) {
  MatchGraph graph;
  std::unordered_map<uint64_t, uint32_t> node_of;
  const auto node_index = [&](image_t image_id, point2D_t idx) {
    const uint64_t key = (static_cast<uint64_t>(image_id) << 32) | idx;
    const auto [it, inserted] = node_of.try_emplace(key, static_cast<uint32_t>(graph.nodes.size()));
    if (inserted) graph.nodes.push_back({image_id, idx});
    return it->second;
  };
  for (size_t p = 0; p < pairs.size(); ++p) {
    const ImagePairMatches& pair = pairs[p];
    const auto it1 = keypoints.find(pair.image_id1);
    const auto it2 = keypoints.find(pair.image_id2);
    if (it1 == keypoints.end() || it2 == keypoints.end()) {
      ThrowError("track builder: pair {} ({}, {}) refers to an image without keypoints", p,
                 pair.image_id1, pair.image_id2);
    }
    for (const auto& [idx1, idx2] : pair.matches) {
      ++result->num_matches;
      if (idx1 >= it1->second.size() || idx2 >= it2->second.size()) {
        ThrowError(
            "track builder: pair {} ({}, {}) matches keypoint {}-{}, but the images have "
            "{} and {} keypoints",
            p, pair.image_id1, pair.image_id2, idx1, idx2, it1->second.size(), it2->second.size());
      }
      if (pair.image_id1 == pair.image_id2) {
        ++result->num_self_matches;
        continue;
      }
      const uint32_t a = node_index(pair.image_id1, idx1);
      const uint32_t b = node_index(pair.image_id2, idx2);
      graph.edges.push_back({std::min(a, b), std::max(a, b), 1});
    }
  }
  MergeDuplicateEdges(&graph.edges);
  return graph;
}

// Connected-component root of every node.
std::vector<uint32_t> ComponentRoots(const MatchGraph& graph) {
  UnionFind components(graph.nodes.size());
  for (const Edge& e : graph.edges) {
    const uint32_t ra = components.Find(e.a), rb = components.Find(e.b);
    if (ra != rb) components.Link(std::min(ra, rb), std::max(ra, rb));
  }
  std::vector<uint32_t> root(graph.nodes.size());
  for (uint32_t n = 0; n < graph.nodes.size(); ++n) root[n] = components.Find(n);
  return root;
}

// Triangles through each edge: common neighbours of its ends within the edges.
void CountTriangleSupport(std::vector<Edge>* edges) {
  std::unordered_map<uint32_t, std::vector<uint32_t>> neighbours;
  for (const Edge& e : *edges) {
    neighbours[e.a].push_back(e.b);
    neighbours[e.b].push_back(e.a);
  }
  for (auto& [n, list] : neighbours) std::sort(list.begin(), list.end());
  for (Edge& e : *edges) {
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
}

// Turns connected components of the match graph into tracks. A component
// that sees an image twice is split (SplitConflicting).
class TrackAssembler {
 public:
  TrackAssembler(const TrackBuilderOptions& options, const KeypointMap& keypoints, MatchGraph graph,
                 TrackBuilderResult* result)
      : options_(options), keypoints_(keypoints), graph_(std::move(graph)),
        root_(ComponentRoots(graph_)), groups_(graph_.nodes.size()), result_(*result) {}

  // Emits every component without conflicts; keeps the others for SplitConflicting.
  void EmitComponents() {
    std::vector<uint32_t> order(graph_.nodes.size());
    std::iota(order.begin(), order.end(), 0u);
    std::stable_sort(order.begin(), order.end(),
                     [&](uint32_t x, uint32_t y) { return root_[x] < root_[y]; });
    for (size_t begin = 0; begin < order.size();) {
      size_t end = begin;
      while (end < order.size() && root_[order[end]] == root_[order[begin]]) ++end;
      std::vector<uint32_t> members(order.begin() + static_cast<long>(begin),
                                    order.begin() + static_cast<long>(end));
      begin = end;
      ++result_.num_components;
      std::vector<image_t> images;
      for (const uint32_t n : members) images.push_back(graph_.nodes[n].image_id);
      std::sort(images.begin(), images.end());
      if (std::adjacent_find(images.begin(), images.end()) == images.end()) {
        Emit(std::move(members));
      } else {
        ++result_.num_conflicting_components;
        conflict_edges_[root_[members[0]]];
        conflicting_.push_back(std::move(members));
      }
    }
  }

  // Splits each conflicting component greedily: strongest edges first (most
  // often matched, then confirmed by the most triangles: a wrong match
  // between two tracks closes none), joining two groups only when they
  // share no image. This keeps the well-supported core of each track.
  void SplitConflicting() {
    if (conflicting_.empty()) return;
    for (const Edge& e : graph_.edges) {
      const auto it = conflict_edges_.find(root_[e.a]);
      if (it != conflict_edges_.end()) it->second.push_back(e);
    }
    for (const std::vector<uint32_t>& members : conflicting_) {
      std::vector<Edge>& component_edges = conflict_edges_.at(root_[members[0]]);
      CountTriangleSupport(&component_edges);
      std::sort(component_edges.begin(), component_edges.end(), [](const Edge& x, const Edge& y) {
        if (x.weight != y.weight) return x.weight > y.weight;
        if (x.support != y.support) return x.support > y.support;
        return x.a != y.a ? x.a < y.a : x.b < y.b;
      });
      JoinGroups(members, component_edges);
      std::map<uint32_t, std::vector<uint32_t>> split;
      for (const uint32_t n : members) split[groups_.Find(n)].push_back(n);
      for (auto& [group_root, group] : split) {
        if (Emit(std::move(group))) ++result_.num_tracks_from_splits;
      }
      for (const auto& [group_root, group] : split) group_images_.erase(group_root);
    }
  }

 private:
  // Adds the members as a track (sorted by image) if long enough.
  bool Emit(std::vector<uint32_t> members) {
    if (static_cast<int>(members.size()) < options_.min_track_length) {
      result_.num_dropped_observations += members.size();
      return false;
    }
    Track track;
    track.reserve(members.size());
    for (const uint32_t n : members) {
      const Node& node = graph_.nodes[n];
      track.push_back(
          {node.image_id, node.keypoint_idx, keypoints_.at(node.image_id)[node.keypoint_idx]});
    }
    std::sort(track.begin(), track.end(), [](const TrackObservation& x, const TrackObservation& y) {
      return x.image_id < y.image_id;
    });
    result_.tracks.push_back(std::move(track));
    return true;
  }

  // Joins the members' groups along the sorted edges while they share no image.
  void JoinGroups(const std::vector<uint32_t>& members, const std::vector<Edge>& edges) {
    for (const uint32_t n : members) group_images_[n] = {graph_.nodes[n].image_id};
    for (const Edge& e : edges) {
      const uint32_t ra = groups_.Find(e.a), rb = groups_.Find(e.b);
      if (ra == rb) continue;
      std::vector<image_t>& ia = group_images_.at(ra);
      std::vector<image_t>& ib = group_images_.at(rb);
      if (!Disjoint(ia, ib)) continue;
      std::vector<image_t> merged;
      merged.reserve(ia.size() + ib.size());
      std::merge(ia.begin(), ia.end(), ib.begin(), ib.end(), std::back_inserter(merged));
      groups_.Link(ra, rb);
      ia = std::move(merged);
      group_images_.erase(rb);
    }
  }

  const TrackBuilderOptions& options_;
  const KeypointMap& keypoints_;
  const MatchGraph graph_;
  const std::vector<uint32_t> root_;
  // Edges of conflicting components, found by their root.
  std::unordered_map<uint32_t, std::vector<Edge>> conflict_edges_;
  std::vector<std::vector<uint32_t>> conflicting_;
  UnionFind groups_;
  std::unordered_map<uint32_t, std::vector<image_t>> group_images_;
  TrackBuilderResult& result_;
};

}  // namespace

void TrackBuilderOptions::Check() const {
  DENSESFM_CHECK_OPTION("track builder", min_track_length >= 2);
}

TrackBuilderResult BuildTracks(const TrackBuilderOptions& options, const KeypointMap& keypoints,
                               const std::vector<ImagePairMatches>& pairs) {
  options.Check();
  TrackBuilderResult result;
  TrackAssembler assembler(options, keypoints, BuildMatchGraph(keypoints, pairs, &result), &result);
  assembler.EmitComponents();
  assembler.SplitConflicting();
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

size_t KeepLongestTracks(size_t max_tracks, std::vector<Track>* tracks) {
  if (max_tracks == 0 || tracks->size() <= max_tracks) return 0;
  const auto draw = [](const Track& track) {
    const TrackObservation& first = track.front();
    uint64_t h = (static_cast<uint64_t>(first.image_id) << 32) ^ first.keypoint_idx;
    h ^= h >> 33;
    h *= 0xff51afd7ed558ccdull;
    h ^= h >> 33;
    h *= 0xc4ceb9fe1a85ec53ull;
    return h ^ (h >> 33);
  };
  std::vector<std::pair<uint64_t, uint32_t>> order;  // (rank key, track index)
  order.reserve(tracks->size());
  for (size_t t = 0; t < tracks->size(); ++t) {
    const Track& track = (*tracks)[t];
    // Longer first: the length in the top bits, inverted; the draw below.
    const uint64_t length = std::min<uint64_t>(track.size(), 0xffff);
    const uint64_t spread = track.empty() ? 0 : draw(track) >> 16;
    order.emplace_back(((0xffff - length) << 48) | spread, static_cast<uint32_t>(t));
  }
  std::nth_element(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(max_tracks),
                   order.end());
  std::vector<char> keep(tracks->size(), 0);
  for (size_t k = 0; k < max_tracks; ++k) keep[order[k].second] = 1;
  size_t kept = 0;
  for (size_t t = 0; t < tracks->size(); ++t) {
    if (!keep[t]) continue;
    if (kept != t) (*tracks)[kept] = std::move((*tracks)[t]);  // Never a self-move.
    ++kept;
  }
  const size_t removed = tracks->size() - kept;
  tracks->resize(kept);
  return removed;
}

}  // namespace densesfm
