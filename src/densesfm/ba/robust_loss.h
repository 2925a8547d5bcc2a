#pragma once
// The bundle adjustment's robust loss as a Ceres loss function. Internal to
// densesfm_ba (bundle adjustment and the intrinsics' uncertainty weight
// observations alike).

#include <ceres/ceres.h>

#include "densesfm/ba/bundle_adjustment.h"

namespace densesfm::ba_internal {

// nullptr for the trivial loss; the caller owns the result.
ceres::LossFunction* MakeLoss(BundleAdjustmentOptions::Loss loss, double scale);

}  // namespace densesfm::ba_internal
