#pragma once
// PLY point clouds: binary little-endian and ASCII; x y z, optional
// red green blue (uchar) and nx ny nz. Other properties are skipped on read.

#include <filesystem>
#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/reconstruction.h"
#include "densesfm/scene/types.h"

namespace densesfm {

struct PointCloud {
  std::vector<Eigen::Vector3d> points;
  std::vector<Vector3ub> colors;          // Empty or one per point.
  std::vector<Eigen::Vector3d> normals;   // Empty or one per point.
};

enum class PlyFormat { kBinaryLittleEndian, kAscii };

// Throws Error naming the file (and line for ASCII) on bad input.
PointCloud ReadPly(const std::filesystem::path& path);
// Written atomically; coordinates as float32 (what viewers expect) unless
// `double_precision` is set.
void WritePly(const std::filesystem::path& path, const PointCloud& cloud,
              PlyFormat format = PlyFormat::kBinaryLittleEndian, bool double_precision = false);

// The model's 3D points with their colours.
PointCloud PointCloudFromReconstruction(const Reconstruction& reconstruction);

}  // namespace densesfm
