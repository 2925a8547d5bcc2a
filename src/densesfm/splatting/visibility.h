#pragma once
// Per-view visibility of the SfM Gaussians (paper Eq. 3): the largest blending
// weight alpha*T of each fixed Gaussian over the pixels of one full-resolution
// forward render. Since alpha <= 0.99, once a pixel's T <= stop_transmittance
// no later Gaussian can reach a weight above 0.99 * stop_transmittance, so each
// pixel stops there (with the default 0.5 the visible/not-visible decision at
// threshold 0.5 is unchanged). Occlusion follows 3DGS's centre-depth order;
// every Gaussian occludes, SfM ones included.

#include <vector>

#include "densesfm/splatting/rasterizer.h"

namespace densesfm {

struct VisibilityOptions {
  double threshold = 0.5;            // epsilon_v: visible if max alpha*T > this.
  double stop_transmittance = 0.5;   // Per-pixel early exit (must be <= threshold / 0.99).
  bool deterministic = false;        // Unused by the max (order-free); kept for symmetry.
  void Check() const;
};

// max alpha*T per fixed Gaussian (index < num_fixed) in this view.
std::vector<float> ComputeSfmVisibility(const Gaussians& gaussians,
                                        const RenderCamera<float>& camera,
                                        const VisibilityOptions& options);

}  // namespace densesfm
