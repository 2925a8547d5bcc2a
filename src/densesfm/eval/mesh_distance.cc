#include "densesfm/eval/mesh_distance.h"

#include <cmath>
#include <limits>

#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/AABB_triangle_primitive.h>
#include <CGAL/Simple_cartesian.h>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

using MeshKernel = CGAL::Simple_cartesian<double>;
using MeshTriangle = MeshKernel::Triangle_3;
using MeshPrimitive =
    CGAL::AABB_triangle_primitive<MeshKernel, std::vector<MeshTriangle>::const_iterator>;
using MeshTree = CGAL::AABB_tree<CGAL::AABB_traits<MeshKernel, MeshPrimitive>>;

MeshKernel::Point_3 ToCgal(const Eigen::Vector3d& p) { return {p.x(), p.y(), p.z()}; }

}  // namespace

struct MeshDistance::Tree {
  std::vector<MeshTriangle> triangles;  // The tree refers to these.
  MeshTree tree;
};

MeshDistance::MeshDistance(const TriangleMesh& mesh) : tree_(std::make_unique<Tree>()) {
  tree_->triangles.reserve(mesh.triangles.size());
  for (const Eigen::Vector3i& t : mesh.triangles) {
    const Eigen::Vector3d& a = mesh.vertices.at(t[0]);
    const Eigen::Vector3d& b = mesh.vertices.at(t[1]);
    const Eigen::Vector3d& c = mesh.vertices.at(t[2]);
    if (!((b - a).cross(c - a).norm() > 0.0)) continue;
    tree_->triangles.emplace_back(ToCgal(a), ToCgal(b), ToCgal(c));
  }
  if (tree_->triangles.empty())
    ThrowError("mesh distance: the mesh has no non-degenerate triangle");
  tree_->tree.rebuild(tree_->triangles.begin(), tree_->triangles.end());
  tree_->tree.accelerate_distance_queries();
  // The tree builds its search structures on the first query; doing it here
  // keeps later concurrent queries read-only.
  (void)tree_->tree.squared_distance(ToCgal(mesh.vertices.at(mesh.triangles[0][0])));
}

MeshDistance::~MeshDistance() = default;

size_t MeshDistance::NumTriangles() const { return tree_->triangles.size(); }

double MeshDistance::Distance(const Eigen::Vector3d& point) const {
  if (!point.allFinite()) return std::numeric_limits<double>::infinity();
  return std::sqrt(tree_->tree.squared_distance(ToCgal(point)));
}

std::vector<double> MeshDistance::Distances(const std::vector<Eigen::Vector3d>& queries) const {
  std::vector<double> distances(queries.size());
  const auto n = static_cast<int64_t>(queries.size());
#pragma omp parallel for schedule(dynamic, 1024)
  for (int64_t i = 0; i < n; ++i) distances[static_cast<size_t>(i)] = Distance(queries[i]);
  return distances;
}

}  // namespace densesfm
