#pragma once
// Gaussian-splatting parameters in structure-of-arrays form. The first
// `num_fixed` Gaussians are the Dense-SfM SfM Gaussians (one per 3D point,
// never optimised); the rest are trainable. Templated on the scalar so the
// gradient checks can run the same code in double.

#include <cmath>
#include <cstddef>
#include <filesystem>
#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/reconstruction.h"

namespace densesfm {

constexpr double kShC0 = 0.28209479177387814;
constexpr double kShC1 = 0.4886025119029199;

// Number of SH coefficients per channel for degree 0 or 1.
inline int NumShCoeffs(int degree) { return (degree + 1) * (degree + 1); }

template <typename T>
struct GaussiansT {
  size_t num_fixed = 0;          // Leading SfM Gaussians: opacity exactly 1, never optimised.
  int sh_degree = 0;             // Storage degree (0 or 1); the active degree is a render argument.
  std::vector<T> mean;           // 3 per Gaussian.
  std::vector<T> log_scale;      // 3 per Gaussian.
  std::vector<T> quat;           // 4 per Gaussian, (w, x, y, z), not necessarily unit.
  std::vector<T> opacity_logit;  // 1 per Gaussian (ignored for fixed ones).
  std::vector<T> sh;             // 3 * NumShCoeffs(sh_degree) per Gaussian: [coeff][channel].

  size_t size() const { return opacity_logit.size(); }
  size_t num_trainable() const { return size() - num_fixed; }
  int sh_stride() const { return 3 * NumShCoeffs(sh_degree); }
  void Reserve(size_t n);
  // Appends one Gaussian; `sh_values` has sh_stride() entries (nullptr: zeros).
  void Append(const T* xyz, const T* log_s, const T* q, T logit, const T* sh_values);
  // Keeps only the Gaussians with keep[i] (fixed ones must be kept).
  void Filter(const std::vector<char>& keep);
  template <typename U>
  GaussiansT<U> Cast() const;
};

using Gaussians = GaussiansT<float>;

inline double Sigmoid(double x) { return 1.0 / (1.0 + std::exp(-x)); }
inline double Logit(double p) { return std::log(p / (1.0 - p)); }

struct SfmGaussianInfo {
  std::vector<point3D_t> point_ids;  // Point of each fixed Gaussian, in Gaussian order.
};

// The fixed SfM block: mu = point, R = I, isotropic scale D_max / f (D_max the
// largest camera depth over the track, f the mean focal length of that view),
// colour = point colour (SH DC; higher bands zero). Points without any
// observation in front of a camera are skipped.
Gaussians SfmGaussiansFromReconstruction(const Reconstruction& reconstruction, int sh_degree,
                                         SfmGaussianInfo* info);

// Standard 3DGS/FSGS initialisation of trainable Gaussians at the given points:
// isotropic scale sqrt(mean squared distance to the 3 nearest other points),
// identity rotation, opacity `opacity`, SH DC from the colour.
void AppendTrainableGaussians(const std::vector<Eigen::Vector3d>& points,
                              const std::vector<Vector3ub>& colors, double opacity,
                              Gaussians* gaussians);

// Mean squared distance of each query to its k nearest points of `points`
// (the query itself, if it is in the set, is excluded when exclude_self).
std::vector<double> MeanKnnSquaredDistance(const std::vector<Eigen::Vector3f>& points, int k,
                                           bool exclude_self,
                                           std::vector<std::vector<size_t>>* neighbours);

// Standard 3DGS .ply (binary little-endian): x y z nx ny nz f_dc_0..2
// [f_rest_*] opacity scale_0..2 rot_0..3, activations stored raw as viewers
// expect. Fixed Gaussians are written with opacity logit(0.99).
void WriteGaussiansPly(const std::filesystem::path& path, const Gaussians& gaussians,
                       bool include_fixed = true);

}  // namespace densesfm
