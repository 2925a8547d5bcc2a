#pragma once
// CPU Gaussian-splatting rasteriser (3DGS forward and backward, see
// docs/DESIGN.md, "Track extension"): EWA projection with the Jacobian clamp and a
// 0.3 px² dilation, 3-sigma boxes, 16x16 tiles filled by a depth sort and a
// counting sort, front-to-back compositing with alpha = min(0.99, o*G),
// alpha < 1/255 skipped and pixels stopped once T would fall below 1e-4.
//
// Semantics (the brute-force reference in the tests follows them exactly):
// a Gaussian touches pixel (i, j), centre (j + 0.5, i + 0.5), only when that
// centre lies inside its box [u - r, u + r] x [v - r, v + r], r = ceil(3 sqrt(
// lambda_max)); Gaussians are composited in the global order of centre depth
// (ties by index). Images are H x W x 3 interleaved, float32 in training.

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/camera.h"
#include "densesfm/scene/image.h"
#include "densesfm/splatting/gaussians.h"

namespace densesfm {

constexpr int kTileSize = 16;

// A pinhole view (distortion is ignored: render undistorted images).
template <typename T>
struct RenderCamera {
  int width = 0;
  int height = 0;
  T fx = 1, fy = 1, cx = 0, cy = 0;
  Eigen::Matrix<T, 3, 3> rotation = Eigen::Matrix<T, 3, 3>::Identity();  // cam_from_world
  Eigen::Matrix<T, 3, 1> translation = Eigen::Matrix<T, 3, 1>::Zero();

  // `scale` resizes the image (0.5 = half resolution); width/height are rounded.
  static RenderCamera FromImage(const Camera& camera, const Image& image, double scale = 1.0);
  Eigen::Matrix<T, 3, 1> Center() const { return -rotation.transpose() * translation; }
};

struct RenderSettings {
  int sh_degree = 0;                // Active SH degree (<= the storage degree).
  float background[3] = {0, 0, 0};  // RGB in [0, 1].
  double near_plane = 0.01;         // Gaussians with camera z below this are culled.
  // Static tile schedule. Results are bit-exact for any thread count either
  // way (per-entry gradients are summed in tile order).
  bool deterministic = false;
  bool use_simd = true;  // AVX2 kernels when the CPU has them.
};

// One projected Gaussian (AoS, what the raster loops read).
template <typename T>
struct Splat {
  T u, v;      // Pixel position of the mean.
  T conic[3];  // Inverse 2D covariance (Q00, Q01, Q11).
  T opacity;
  T rgb[3];
  int32_t x0, y0, x1, y1;  // Inclusive pixel-index box; x0 > x1 when culled.
  // Alpha support, computed once per splat for the raster kernels
  // (raster_internal::SetAlphaSupport): log(255 opacity) padded (< 0:
  // invisible), and the ellipse's half height in rows (< 0: no narrowing).
  T alpha_threshold, row_extent;
};

template <typename T>
struct RenderResult {
  int width = 0, height = 0;
  std::vector<T> color;       // H*W*3, composited colour plus T*background.
  std::vector<T> final_T;     // H*W transmittance after the last composited Gaussian.
  std::vector<int32_t> last;  // H*W: number of tile-list entries the pixel walked.
  // State kept for the backward pass.
  std::vector<Splat<T>> splats;        // One per Gaussian.
  std::vector<T> depth;                // Camera z per Gaussian.
  std::vector<uint32_t> tile_offsets;  // Per tile, into tile_ids; size num_tiles + 1.
  std::vector<uint32_t> tile_ids;      // Gaussian indices, depth-ordered per tile.
  std::vector<uint32_t> depth_order;   // Visible Gaussians, nearest first.
  size_t num_visible = 0;              // Gaussians that survived culling.
  int tiles_x = 0, tiles_y = 0;
};

// Gradients of the trainable Gaussians (index i - num_fixed), accumulated.
template <typename T>
struct GaussianGradients {
  std::vector<T> mean, log_scale, quat, opacity_logit, sh;
  void Resize(const GaussiansT<T>& g);  // Zeroed, sized for g's trainable block.
  void Zero();
};

template <typename T>
void RenderForward(const GaussiansT<T>& gaussians, const RenderCamera<T>& camera,
                   const RenderSettings& settings, RenderResult<T>* result);

// d_color: dL/dcolor (H*W*3). Adds the parameter gradients to `grads` and, if
// given, writes the per-view NDC norm of dL/dmean2D for each trainable
// Gaussian (0 when culled) into mean2d_ndc_norm (size num_trainable).
template <typename T>
void RenderBackward(const GaussiansT<T>& gaussians, const RenderCamera<T>& camera,
                    const RenderSettings& settings, const RenderResult<T>& forward,
                    const std::vector<T>& d_color, GaussianGradients<T>* grads,
                    std::vector<T>* mean2d_ndc_norm = nullptr);

// True when the AVX2 kernels are compiled in and the CPU supports them.
bool RasterizerHasAvx2();

}  // namespace densesfm
