#include "densesfm/eval/mesh_distance.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "densesfm/eval/point_cloud_eval.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

// The unit square in the z = 0 plane as two triangles, plus a degenerate one.
TriangleMesh UnitSquare() {
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  mesh.triangles = {{0, 1, 2}, {0, 2, 3}, {0, 0, 1}};
  return mesh;
}

TEST(MeshDistance, IsExactToFacesEdgesAndCorners) {
  const MeshDistance mesh(UnitSquare());
  EXPECT_EQ(mesh.NumTriangles(), 2u);
  EXPECT_NEAR(mesh.Distance({0.3, 0.6, 0.004}), 0.004, 1e-12);   // Above a face.
  EXPECT_NEAR(mesh.Distance({0.5, -0.03, -0.04}), 0.05, 1e-12);  // Beyond an edge.
  EXPECT_NEAR(mesh.Distance({1.2, 1.0, 0.0}), 0.2, 1e-12);       // Beyond a corner.
  EXPECT_NEAR(mesh.Distance({0.5, 0.5, 0.0}), 0.0, 1e-12);       // On the shared diagonal.
  const std::vector<double> many =
      mesh.Distances({{0.1, 0.1, 0.01}, {2, 0.5, 0}, {std::nan(""), 0, 0}});
  ASSERT_EQ(many.size(), 3u);
  EXPECT_NEAR(many[0], 0.01, 1e-12);
  EXPECT_NEAR(many[1], 1.0, 1e-12);
  EXPECT_EQ(many[2], std::numeric_limits<double>::infinity());
}

TEST(MeshDistance, RejectsMeshesWithoutArea) {
  TriangleMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  mesh.triangles = {{0, 1, 2}};
  EXPECT_THROW(MeshDistance{mesh}, Error);
}

// Against sparse GT samples, points on the surface between the samples look
// inaccurate; against the mesh they are exact.
TEST(MeshDistance, AccuracyFromTheMeshIgnoresTheSampleSpacing) {
  std::vector<Eigen::Vector3d> gt_samples, reconstruction;
  for (int i = 0; i <= 10; ++i) {
    for (int j = 0; j <= 10; ++j) gt_samples.emplace_back(0.1 * i, 0.1 * j, 0.0);
  }
  for (int i = 0; i < 40; ++i) {
    for (int j = 0; j < 40; ++j)
      reconstruction.emplace_back(0.025 * i + 0.0125, 0.025 * j + 0.0125, 0.002);
  }
  PointCloudEvalOptions options;
  options.tolerances = {0.01};
  options.voxel_size = 0.05;
  const PointCloudEvaluation to_points = EvaluatePointCloud(reconstruction, gt_samples, options);
  const MeshDistance mesh(UnitSquare());
  const PointCloudEvaluation to_mesh =
      EvaluatePointCloud(reconstruction, gt_samples, options, mesh);
  EXPECT_LT(to_points.accuracy[0], 0.5);
  EXPECT_DOUBLE_EQ(to_mesh.accuracy[0], 1.0);
  EXPECT_TRUE(to_mesh.accuracy_to_mesh);
  EXPECT_FALSE(to_points.accuracy_to_mesh);
  EXPECT_DOUBLE_EQ(to_mesh.completeness[0], to_points.completeness[0]);
}

}  // namespace
}  // namespace densesfm
