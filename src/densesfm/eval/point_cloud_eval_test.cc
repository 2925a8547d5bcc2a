#include "densesfm/eval/point_cloud_eval.h"

#include <limits>
#include <random>

#include <gtest/gtest.h>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

using V = Eigen::Vector3d;
using Cell = Eigen::Matrix<int64_t, 3, 1>;

PointCloudEvalOptions Options(std::vector<double> tolerances, double voxel_size) {
  PointCloudEvalOptions options;
  options.tolerances = std::move(tolerances);
  options.voxel_size = voxel_size;
  return options;
}

TEST(PointCloudEval, VoxelIndexFloorsNegatives) {
  EXPECT_EQ(VoxelIndex(V(-0.2, 0.0, 1.5), 1.0, 0.0), Cell(-1, 0, 1));
  EXPECT_EQ(VoxelIndex(V(-0.2, 0.0, 1.5), 1.0, 0.5), Cell(0, 0, 2));
  EXPECT_EQ(VoxelIndex(V(-1.0, -0.75, -0.03), 1.0, 0.5), Cell(-1, -1, 0));
  EXPECT_EQ(VoxelIndex(V(-0.025, 0.035, 0.0), 0.01, 0.0), Cell(-3, 3, 0));
  EXPECT_THROW(VoxelIndex(V(std::numeric_limits<double>::quiet_NaN(), 0, 0), 1.0, 0.0), Error);
}

TEST(PointCloudEval, IdenticalCloudsScoreOne) {
  std::vector<V> points;
  for (int i = -5; i < 5; ++i) points.emplace_back(0.013 * i, 0.02 * i, -0.007 * i);
  const PointCloudEvaluation eval = EvaluatePointCloud(points, points);
  ASSERT_EQ(eval.accuracy.size(), 3u);
  for (size_t t = 0; t < 3; ++t) {
    EXPECT_EQ(eval.accuracy[t], 1.0);
    EXPECT_EQ(eval.completeness[t], 1.0);
    EXPECT_EQ(eval.f1[t], 1.0);
  }
}

TEST(PointCloudEval, KnownOffsetsOnAGrid) {
  // One point per unit cell along x, at (i + 1/4, 1/4, 1/4): each point has its
  // own cell in both grids. Reconstruction points are offset in z by d_i.
  const std::vector<double> offsets = {0, 0, 0.0625, 0.125, 0.125, 0.1875, 0, 0, 0, 0};
  std::vector<V> gt, rec;
  for (size_t i = 0; i < offsets.size(); ++i) {
    gt.emplace_back(i + 0.25, 0.25, 0.25);
    rec.emplace_back(i + 0.25, 0.25, 0.25 + offsets[i]);
  }
  rec.emplace_back(10.25, 0.25, 0.25);  // 1 away from the last GT point.
  const PointCloudEvaluation eval = EvaluatePointCloud(rec, gt, Options({0.1, 0.2, 2.0}, 1.0));
  EXPECT_EQ(eval.num_reconstruction_cells, 22u);
  EXPECT_EQ(eval.num_gt_cells, 20u);
  EXPECT_DOUBLE_EQ(eval.accuracy[0], 7.0 / 11.0);
  EXPECT_DOUBLE_EQ(eval.accuracy[1], 10.0 / 11.0);
  EXPECT_DOUBLE_EQ(eval.accuracy[2], 1.0);
  EXPECT_DOUBLE_EQ(eval.completeness[0], 0.7);
  EXPECT_DOUBLE_EQ(eval.completeness[1], 1.0);
  EXPECT_DOUBLE_EQ(eval.completeness[2], 1.0);
  const double a = 7.0 / 11.0, c = 0.7;
  EXPECT_DOUBLE_EQ(eval.f1[0], 2 * a * c / (a + c));
}

TEST(PointCloudEval, DuplicatePointsInOneVoxelAddNoWeight) {
  const std::vector<V> gt = {V(0.25, 0.25, 0.25)};
  std::vector<V> rec = {V(0.25, 0.25, 0.25)};
  for (int i = 0; i < 100; ++i) rec.emplace_back(5.25, 0.25, 0.25);  // Inaccurate, one cell.
  const PointCloudEvaluation eval = EvaluatePointCloud(rec, gt, Options({0.1}, 1.0));
  EXPECT_DOUBLE_EQ(eval.accuracy[0], 0.5);  // Per point it would be 1/101.
  EXPECT_DOUBLE_EQ(eval.completeness[0], 1.0);
}

TEST(PointCloudEval, AveragesOverCellsOfBothGrids) {
  // Grid 0: one cell {acc, acc, inacc} = 2/3. Grid 0.5: {acc, acc} = 1 and {inacc} = 0.
  const std::vector<V> gt = {V(0.25, 0.25, 0.25), V(0.4, 0.25, 0.25)};
  const std::vector<V> rec = {V(0.25, 0.25, 0.25), V(0.4, 0.25, 0.25), V(0.75, 0.25, 0.25)};
  const PointCloudEvaluation eval = EvaluatePointCloud(rec, gt, Options({0.1}, 1.0));
  EXPECT_EQ(eval.num_reconstruction_cells, 3u);
  EXPECT_DOUBLE_EQ(eval.accuracy[0], (2.0 / 3.0 + 1.0 + 0.0) / 3.0);
}

TEST(PointCloudEval, NegativeCoordinatesStraddlingZero) {
  // floor puts -0.75, -0.25 in cell -1 and 0.25 in cell 0 (grid 0); with the
  // half shift -0.75 -> -1 and -0.25, 0.25 -> 0. Truncation would merge them.
  const std::vector<V> gt = {V(-0.75, 0.25, 0.25), V(-0.25, 0.25, 0.25)};
  const std::vector<V> rec = {V(-0.75, 0.25, 0.25), V(-0.25, 0.25, 0.25), V(0.25, 0.25, 0.25)};
  const PointCloudEvaluation eval = EvaluatePointCloud(rec, gt, Options({0.1}, 1.0));
  EXPECT_EQ(eval.num_reconstruction_cells, 4u);
  EXPECT_DOUBLE_EQ(eval.accuracy[0], (1.0 + 0.0 + 1.0 + 0.5) / 4.0);
  // Voxel size scales: the same cloud in centimetres with 0.01 voxels.
  std::vector<V> gt_cm, rec_cm;
  for (const V& p : gt) gt_cm.push_back(p * 0.01);
  for (const V& p : rec) rec_cm.push_back(p * 0.01);
  const PointCloudEvaluation eval_cm = EvaluatePointCloud(rec_cm, gt_cm, Options({0.001}, 0.01));
  EXPECT_DOUBLE_EQ(eval_cm.accuracy[0], 0.625);
}

TEST(PointCloudEval, EmptyReconstructionScoresZero) {
  const std::vector<V> gt = {V(0, 0, 0), V(1, 0, 0)};
  const PointCloudEvaluation eval = EvaluatePointCloud({}, gt);
  for (size_t t = 0; t < 3; ++t) {
    EXPECT_EQ(eval.accuracy[t], 0.0);
    EXPECT_EQ(eval.completeness[t], 0.0);
    EXPECT_EQ(eval.f1[t], 0.0);
  }
  const PointCloudEvaluation no_gt = EvaluatePointCloud(gt, {});
  EXPECT_EQ(no_gt.accuracy[0], 0.0);
}

TEST(PointCloudEval, KdTreeMatchesBruteForce) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  std::vector<V> reference(3000), queries(500);
  for (V& p : reference) p = V(uniform(rng), uniform(rng), uniform(rng));
  for (V& p : queries) p = V(uniform(rng), uniform(rng), uniform(rng)) * 1.2;
  const std::vector<double> distances = NearestNeighborDistances(reference, queries);
  for (size_t i = 0; i < queries.size(); ++i) {
    double best = std::numeric_limits<double>::infinity();
    for (const V& r : reference) best = std::min(best, (r - queries[i]).norm());
    EXPECT_NEAR(distances[i], best, 1e-12);
  }
}

TEST(PointCloudEval, BadInputThrows) {
  const std::vector<V> gt = {V(0, 0, 0)};
  EXPECT_THROW(EvaluatePointCloud(gt, gt, Options({0.01, -0.02}, 0.01)), Error);
  EXPECT_THROW(EvaluatePointCloud(gt, gt, Options({0.01}, 0.0)), Error);
  EXPECT_THROW(EvaluatePointCloud(gt, gt, Options({}, 0.01)), Error);
  const std::vector<V> bad = {V(0, std::numeric_limits<double>::infinity(), 0)};
  EXPECT_THROW(EvaluatePointCloud(bad, gt), Error);
  EXPECT_THROW(EvaluatePointCloud(gt, bad), Error);
}

}  // namespace
}  // namespace densesfm
