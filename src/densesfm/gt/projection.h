#pragma once
// Camera matrix functions shared by the importers.

#include <string>

#include <Eigen/Core>

#include "densesfm/scene/rigid3.h"
#include "densesfm/scene/types.h"

namespace densesfm {

// Decomposes P = s * K [R | t] (any non-zero scale s, either sign) by RQ:
// K upper triangular with positive diagonal and K(2,2) = 1, det(R) = +1.
// Throws Error mentioning `source` when the left 3x3 block is singular or P
// is not finite.
void DecomposeProjectionMatrix(const Matrix3x4d& P, const std::string& source, Eigen::Matrix3d* K,
                               Rigid3d* cam_from_world);

// The rotation nearest to M (SVD). Throws Error mentioning `source` when M is
// not within `tolerance` (max abs entry of MᵀM - I) of a rotation, or det < 0.
Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& M, double tolerance,
                                const std::string& source);

}  // namespace densesfm
