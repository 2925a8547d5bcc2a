#pragma once
// Id types of the scene model, as in COLMAP 3.8 files.

#include <cstdint>
#include <limits>

#include <Eigen/Core>

namespace densesfm {

using camera_t = uint32_t;
using image_t = uint32_t;
using point2D_t = uint32_t;
using point3D_t = uint64_t;

constexpr camera_t kInvalidCameraId = std::numeric_limits<camera_t>::max();
constexpr image_t kInvalidImageId = std::numeric_limits<image_t>::max();
constexpr point2D_t kInvalidPoint2DIdx = std::numeric_limits<point2D_t>::max();
// COLMAP writes -1 as uint64 for "no 3D point".
constexpr point3D_t kInvalidPoint3DId = std::numeric_limits<point3D_t>::max();

using Matrix3x4d = Eigen::Matrix<double, 3, 4>;
using Vector3ub = Eigen::Matrix<uint8_t, 3, 1>;

}  // namespace densesfm
