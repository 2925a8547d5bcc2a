#include "densesfm/gt/projection.h"

#include <cmath>

#include <Eigen/Dense>

#include "densesfm/util/error.h"

namespace densesfm {

void DecomposeProjectionMatrix(const Matrix3x4d& P_in, const std::string& source,
                               Eigen::Matrix3d* K, Rigid3d* cam_from_world) {
  if (!P_in.allFinite()) ThrowError("{}: projection matrix has non-finite entries", source);
  Matrix3x4d P = P_in;
  // Scale-invariant singularity test: det of the row-normalised 3x3 block.
  Eigen::Matrix3d M = P.leftCols<3>();
  Eigen::Matrix3d M_unit = M;
  for (int r = 0; r < 3; ++r) {
    const double norm = M_unit.row(r).norm();
    if (norm == 0.0) ThrowError("{}: singular projection matrix (zero row {})", source, r + 1);
    M_unit.row(r) /= norm;
  }
  if (std::abs(M_unit.determinant()) < 1e-9) {
    ThrowError("{}: singular projection matrix (left 3x3 block has rank < 3)", source);
  }
  // P is defined up to scale, including sign: choose the sign with det > 0 so
  // that R comes out with det +1 once K's diagonal is positive.
  if (M.determinant() < 0) {
    P = -P;
    M = -M;
  }
  // RQ via QR of the row-reversed transpose: with J the reversal permutation,
  // (J M)ᵀ = Q U gives M = (J Uᵀ J)(J Qᵀ), the first factor upper triangular.
  Eigen::Matrix3d J = Eigen::Matrix3d::Zero();
  J(0, 2) = J(1, 1) = J(2, 0) = 1.0;
  const Eigen::HouseholderQR<Eigen::Matrix3d> qr((J * M).transpose());
  const Eigen::Matrix3d Q = qr.householderQ();
  const Eigen::Matrix3d U = qr.matrixQR().triangularView<Eigen::Upper>();
  Eigen::Matrix3d k = J * U.transpose() * J;
  Eigen::Matrix3d R = J * Q.transpose();
  // Make K's diagonal positive; D² = I keeps K R unchanged.
  const Eigen::Vector3d d(k(0, 0) < 0 ? -1.0 : 1.0, k(1, 1) < 0 ? -1.0 : 1.0,
                          k(2, 2) < 0 ? -1.0 : 1.0);
  k = k * d.asDiagonal();
  R = d.asDiagonal() * R;
  const Eigen::Vector3d t = k.triangularView<Eigen::Upper>().solve(P.col(3));
  const double scale = k(2, 2);
  k /= scale;
  k(2, 0) = k(2, 1) = k(1, 0) = 0.0;  // Exact zeros below the diagonal.
  if (!k.allFinite() || !R.allFinite() || !t.allFinite() || R.determinant() < 0.5) {
    ThrowError("{}: projection matrix could not be decomposed", source);
  }
  *K = k;
  Eigen::Quaterniond q(R);
  q.normalize();
  *cam_from_world = Rigid3d(q, t);
}

Eigen::Matrix3d NearestRotation(const Eigen::Matrix3d& M, double tolerance,
                                const std::string& source) {
  if (!M.allFinite()) ThrowError("{}: rotation has non-finite entries", source);
  const double deviation = (M.transpose() * M - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (deviation > tolerance) {
    ThrowError("{}: rotation matrix is not orthonormal (max |RᵀR - I| = {:.3g})", source,
               deviation);
  }
  if (M.determinant() < 0) ThrowError("{}: rotation matrix has det < 0 (a reflection)", source);
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return svd.matrixU() * svd.matrixV().transpose();
}

}  // namespace densesfm
