#pragma once
// Exact Euclidean distance from points to a triangle mesh (an AABB tree of
// the triangles), for accuracy against a complete GT surface: nearest-GT-point
// distances are bounded below by half the sample spacing and cannot judge a
// tolerance finer than it.

#include <memory>
#include <vector>

#include <Eigen/Core>

#include "densesfm/io/ply.h"

namespace densesfm {

class MeshDistance {
 public:
  // Degenerate (zero-area) triangles are dropped. Throws Error when no
  // triangle is left.
  explicit MeshDistance(const TriangleMesh& mesh);
  ~MeshDistance();
  MeshDistance(const MeshDistance&) = delete;
  MeshDistance& operator=(const MeshDistance&) = delete;

  size_t NumTriangles() const;
  double Distance(const Eigen::Vector3d& point) const;
  // One distance per query, in parallel (OpenMP); +inf for non-finite queries.
  std::vector<double> Distances(const std::vector<Eigen::Vector3d>& queries) const;

 private:
  struct Tree;
  std::unique_ptr<Tree> tree_;
};

}  // namespace densesfm
