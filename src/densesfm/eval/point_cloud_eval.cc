#include "densesfm/eval/point_cloud_eval.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <utility>

#include <nanoflann.hpp>

#include "densesfm/eval/mesh_distance.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

using CellKey = Eigen::Matrix<int64_t, 3, 1>;

// nanoflann dataset adaptor over a vector of points (no copy).
struct CloudAdaptor {
  const std::vector<Eigen::Vector3d>& points;
  size_t kdtree_get_point_count() const { return points.size(); }
  double kdtree_get_pt(size_t idx, size_t dim) const {
    return points[idx][static_cast<Eigen::Index>(dim)];
  }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};

using KdTree =
    nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, CloudAdaptor>,
                                        CloudAdaptor, 3, size_t>;

// Grid shifts in voxels, as in ETH3D.
constexpr std::array<double, 2> kGridShifts = {0.0, 0.5};

}  // namespace

void PointCloudEvalOptions::Check() const {
  DENSESFM_CHECK_OPTION("point cloud evaluation", !tolerances.empty());
  for (const double t : tolerances) {
    DENSESFM_CHECK_OPTION("point cloud evaluation", std::isfinite(t) && t > 0.0);
  }
  DENSESFM_CHECK_OPTION("point cloud evaluation", std::isfinite(voxel_size) && voxel_size > 0.0);
}

Eigen::Matrix<int64_t, 3, 1> VoxelIndex(const Eigen::Vector3d& point, double voxel_size,
                                        double shift) {
  // Beyond 2^62 cells the int64 conversion would overflow.
  constexpr double kLimit = 4.6e18;
  CellKey key;
  for (int i = 0; i < 3; ++i) {
    const double cell = std::floor(point[i] / voxel_size + shift);
    if (!std::isfinite(cell) || std::abs(cell) > kLimit) {
      ThrowError("point ({}, {}, {}) is not finite or too far out for voxel size {}", point.x(),
                 point.y(), point.z(), voxel_size);
    }
    key[i] = static_cast<int64_t>(cell);
  }
  return key;
}

std::vector<double> NearestNeighborDistances(const std::vector<Eigen::Vector3d>& reference,
                                             const std::vector<Eigen::Vector3d>& queries) {
  std::vector<double> distances(queries.size(), std::numeric_limits<double>::infinity());
  if (reference.empty() || queries.empty()) return distances;
  for (const Eigen::Vector3d& p : reference) {
    if (!p.allFinite()) ThrowError("point cloud evaluation: a reference point is not finite");
  }
  const CloudAdaptor adaptor{reference};
  const KdTree tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(10));
  const auto n = static_cast<std::ptrdiff_t>(queries.size());
#pragma omp parallel for schedule(static)
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& q = queries[static_cast<size_t>(i)];
    if (!q.allFinite()) continue;  // Stays +inf; VoxelIndex rejects it later.
    size_t index = 0;
    double squared = 0.0;
    nanoflann::KNNResultSet<double> result(1);
    result.init(&index, &squared);
    tree.findNeighbors(result, q.data(), nanoflann::SearchParams());
    distances[static_cast<size_t>(i)] = std::sqrt(squared);
  }
  return distances;
}

std::vector<double> VoxelAveragedFractions(const std::vector<Eigen::Vector3d>& points,
                                           const std::vector<double>& distances,
                                           const std::vector<double>& tolerances, double voxel_size,
                                           size_t* num_cells) {
  if (distances.size() != points.size()) {
    ThrowError("point cloud evaluation: {} distances for {} points", distances.size(),
               points.size());
  }
  const size_t num_tolerances = tolerances.size();
  std::vector<double> sums(num_tolerances, 0.0);
  size_t count = 0;
  // Sorting (cell, point) pairs groups each cell's points into one run; this
  // is several times faster than a hash map with millions of cells.
  std::vector<std::pair<std::array<int64_t, 3>, size_t>> entries(points.size());
  std::vector<size_t> within(num_tolerances);
  for (const double shift : kGridShifts) {
    for (size_t i = 0; i < points.size(); ++i) {
      const CellKey key = VoxelIndex(points[i], voxel_size, shift);
      entries[i] = {{key[0], key[1], key[2]}, i};
    }
    std::sort(entries.begin(), entries.end());
    for (size_t begin = 0; begin < entries.size();) {
      size_t end = begin;
      std::fill(within.begin(), within.end(), 0);
      for (; end < entries.size() && entries[end].first == entries[begin].first; ++end) {
        const double distance = distances[entries[end].second];
        for (size_t t = 0; t < num_tolerances; ++t) within[t] += distance <= tolerances[t] ? 1 : 0;
      }
      for (size_t t = 0; t < num_tolerances; ++t) {
        sums[t] += static_cast<double>(within[t]) / static_cast<double>(end - begin);
      }
      ++count;
      begin = end;
    }
  }
  if (num_cells != nullptr) *num_cells = count;
  std::vector<double> fractions(num_tolerances, 0.0);
  if (count > 0) {
    for (size_t t = 0; t < num_tolerances; ++t) fractions[t] = sums[t] / static_cast<double>(count);
  }
  return fractions;
}

namespace {

PointCloudEvaluation ScorePointCloud(const std::vector<Eigen::Vector3d>& reconstruction,
                                     const std::vector<Eigen::Vector3d>& gt,
                                     const PointCloudEvalOptions& options,
                                     const std::vector<double>& rec_to_gt) {
  PointCloudEvaluation result;
  result.tolerances = options.tolerances;
  result.num_reconstruction_points = reconstruction.size();
  result.num_gt_points = gt.size();
  const std::vector<double> gt_to_rec = NearestNeighborDistances(reconstruction, gt);
  // Distances are +inf against an empty cloud, so empty inputs score 0.
  result.accuracy = VoxelAveragedFractions(reconstruction, rec_to_gt, options.tolerances,
                                           options.voxel_size, &result.num_reconstruction_cells);
  result.completeness = VoxelAveragedFractions(gt, gt_to_rec, options.tolerances,
                                               options.voxel_size, &result.num_gt_cells);
  for (size_t t = 0; t < options.tolerances.size(); ++t) {
    const double a = result.accuracy[t], c = result.completeness[t];
    result.f1.push_back(a + c > 0.0 ? 2.0 * a * c / (a + c) : 0.0);
  }
  return result;
}

}  // namespace

PointCloudEvaluation EvaluatePointCloud(const std::vector<Eigen::Vector3d>& reconstruction,
                                        const std::vector<Eigen::Vector3d>& gt,
                                        const PointCloudEvalOptions& options) {
  options.Check();
  return ScorePointCloud(reconstruction, gt, options, NearestNeighborDistances(gt, reconstruction));
}

PointCloudEvaluation EvaluatePointCloud(const std::vector<Eigen::Vector3d>& reconstruction,
                                        const std::vector<Eigen::Vector3d>& gt,
                                        const PointCloudEvalOptions& options,
                                        const MeshDistance& mesh) {
  options.Check();
  PointCloudEvaluation result =
      ScorePointCloud(reconstruction, gt, options, mesh.Distances(reconstruction));
  result.accuracy_to_mesh = true;
  return result;
}

}  // namespace densesfm
