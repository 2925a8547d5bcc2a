#pragma once
// PLY point clouds and triangle meshes: binary little-endian and ASCII; x y z,
// optional red green blue (uchar) and nx ny nz, faces. Other properties are
// skipped on read.

#include <filesystem>
#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/reconstruction.h"
#include "densesfm/scene/types.h"

namespace densesfm {

struct PointCloud {
  std::vector<Eigen::Vector3d> points;
  std::vector<Vector3ub> colors;         // Empty or one per point.
  std::vector<Eigen::Vector3d> normals;  // Empty or one per point.
};

// Triangles index `vertices`; polygons are fan-triangulated on read.
struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<Eigen::Vector3i> triangles;
};

enum class PlyFormat { kBinaryLittleEndian, kAscii };

// Throws Error naming the file (and line for ASCII) on bad input.
PointCloud ReadPly(const std::filesystem::path& path);
// The vertex element and the face element's vertex_indices (or vertex_index)
// lists. Throws Error naming the file when there are no faces or an index is
// out of range.
TriangleMesh ReadPlyMesh(const std::filesystem::path& path);
// Written atomically; coordinates as float32 (what viewers expect) unless
// `double_precision` is set.
void WritePly(const std::filesystem::path& path, const PointCloud& cloud,
              PlyFormat format = PlyFormat::kBinaryLittleEndian, bool double_precision = false);

// The model's 3D points with their colours.
PointCloud PointCloudFromReconstruction(const Reconstruction& reconstruction);

}  // namespace densesfm
