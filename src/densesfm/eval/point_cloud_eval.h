#pragma once
// ETH3D-style accuracy / completeness of a reconstructed point cloud against a
// GT point cloud (paper §4.3; docs/DESIGN.md, "Evaluation"), WITHOUT ETH3D's laser-beam occlusion
// model: every reconstruction point is either accurate (nearest GT point
// within τ) or inaccurate, so points in unscanned space lower accuracy here
// while the ETH3D program would ignore them. Numbers are therefore a lower
// bound on (and not directly comparable to) ETH3D accuracy; completeness
// follows ETH3D exactly.
//
// Both measures are averaged per voxel so density does not matter: each
// point falls into one cell of each of two grids (shifts 0 and 0.5 voxels),
// and the mean runs over the occupied cells of both grids together.

#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace densesfm {

struct PointCloudEvalOptions {
  std::vector<double> tolerances = {0.01, 0.02, 0.05};  // Model units (metres for ETH3D).
  double voxel_size = 0.01;
  void Check() const;
};

struct PointCloudEvaluation {
  std::vector<double> tolerances;
  // Fractions 0..1, one per tolerance.
  std::vector<double> accuracy;
  std::vector<double> completeness;
  std::vector<double> f1;  // 2AC/(A+C); 0 when A+C = 0.
  size_t num_reconstruction_points = 0;
  size_t num_gt_points = 0;
  size_t num_reconstruction_cells = 0;  // Occupied cells, both grids together.
  size_t num_gt_cells = 0;
  bool accuracy_to_mesh = false;  // Accuracy from exact distances to a GT mesh.
};

class MeshDistance;

// Cell index floor(p / voxel_size + shift) per axis (floor, not truncation,
// so -0.2 maps to -1). Throws Error for non-finite or out-of-range points.
Eigen::Matrix<int64_t, 3, 1> VoxelIndex(const Eigen::Vector3d& point, double voxel_size,
                                        double shift);

// Distance from each query point to its nearest neighbour among `reference`
// (+inf when `reference` is empty). Uses a k-d tree and OpenMP.
std::vector<double> NearestNeighborDistances(const std::vector<Eigen::Vector3d>& reference,
                                             const std::vector<Eigen::Vector3d>& queries);

// Per tolerance: mean over the occupied cells of both grids of the fraction
// of the cell's points whose distance is <= tolerance. 0 without points.
std::vector<double> VoxelAveragedFractions(const std::vector<Eigen::Vector3d>& points,
                                           const std::vector<double>& distances,
                                           const std::vector<double>& tolerances, double voxel_size,
                                           size_t* num_cells = nullptr);

// An empty reconstruction scores 0 everywhere; so does an empty GT.
PointCloudEvaluation EvaluatePointCloud(const std::vector<Eigen::Vector3d>& reconstruction,
                                        const std::vector<Eigen::Vector3d>& gt,
                                        const PointCloudEvalOptions& options = {});
// The same with accuracy as the exact distance of each reconstruction point to
// the GT mesh (completeness still against the GT points).
PointCloudEvaluation EvaluatePointCloud(const std::vector<Eigen::Vector3d>& reconstruction,
                                        const std::vector<Eigen::Vector3d>& gt,
                                        const PointCloudEvalOptions& options,
                                        const MeshDistance& mesh);

}  // namespace densesfm
