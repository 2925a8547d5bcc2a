#pragma once
// Photometric loss of 3DGS/FSGS: (1 - lambda) * L1 + lambda * (1 - SSIM), SSIM
// with an 11x11 Gaussian window (sigma 1.5), zero padding, C1 = 0.01²,
// C2 = 0.03², averaged over pixels and channels. Images are H x W x 3.

#include <vector>

namespace densesfm {

// Returns the loss; writes dL/d(rendered) when d_rendered is not null.
template <typename T>
T PhotometricLoss(const std::vector<T>& rendered, const std::vector<T>& target, int width,
                  int height, double lambda_dssim, std::vector<T>* d_rendered);

// Mean SSIM alone (for reporting).
template <typename T>
T MeanSsim(const std::vector<T>& a, const std::vector<T>& b, int width, int height);

}  // namespace densesfm
