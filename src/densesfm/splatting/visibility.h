#pragma once
// Per-view visibility of the SfM Gaussians (paper Eq. 3): the largest blending
// weight alpha*T of each fixed Gaussian over the pixels of one full-resolution
// forward render. Since alpha <= 0.99, once a pixel's T <= stop_transmittance
// no later Gaussian can reach a weight above 0.99 * stop_transmittance, so each
// pixel stops there (with the default 0.5 the visible/not-visible decision at
// threshold 0.5 is unchanged). Occlusion follows 3DGS's centre-depth order;
// every Gaussian occludes, SfM ones included.
//
// Two departures from the literal Eq. 3, both options (0 gives the literal
// pass) and both measured in track_extension_test.cc:
// - occluder_depth_margin: T for an SfM Gaussian at centre depth d only counts
//   Gaussians with centre depth < (1 - margin) d. Splats of the same surface
//   (neighbouring SfM points, trainable Gaussians fitted to that surface) sit
//   at nearly the same depth and otherwise hide each other in about half the
//   cases, which is what halved the recall.
// - min_sigma_px: SfM Gaussians are widened to at least this image-space sigma
//   so that views much farther than D_max still cover a pixel centre.

#include <vector>

#include "densesfm/splatting/rasterizer.h"

namespace densesfm {

struct VisibilityOptions {
  double threshold = 0.5;               // epsilon_v: visible if max alpha*T > this.
  double stop_transmittance = 0.5;      // Per-pixel early exit (must be <= threshold / 0.99).
  double occluder_depth_margin = 0.03;  // Relative; 0 = plain 3DGS compositing order.
  double min_sigma_px = 0.5;            // 0 = SfM Gaussians as trained.
  void Check() const;
};

// max alpha*T per fixed Gaussian (index < num_fixed) in this view.
std::vector<float> ComputeSfmVisibility(const Gaussians& gaussians,
                                        const RenderCamera<float>& camera,
                                        const VisibilityOptions& options);

}  // namespace densesfm
