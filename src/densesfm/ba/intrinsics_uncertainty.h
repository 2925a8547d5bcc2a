#pragma once
// How well a model's observations determine each camera's intrinsics: the
// marginal standard deviation of every intrinsic parameter with all poses and
// points free. The Gauss-Newton information matrix of the reprojection
// errors (weighted as the bundle adjustment's robust loss weights them) is
// reduced to the cameras by eliminating each point (Schur complement), the
// seven-dimensional similarity gauge is projected out, and the inverse is
// scaled by the residual variance. Intrinsics are gauge-invariant, so their
// marginals do not depend on how the gauge is fixed. A parameter that trades
// off against the poses (the principal point under a narrow field of view)
// gets a large deviation; one that dense tracks over many views pin down, a
// small one (docs/DESIGN.md, "Self-calibration").

#include <vector>

#include "densesfm/ba/bundle_adjustment.h"
#include "densesfm/scene/reconstruction.h"

namespace densesfm {

struct IntrinsicsUncertaintyOptions {
  BundleAdjustmentOptions::Loss loss = BundleAdjustmentOptions::Loss::kCauchy;
  double loss_scale = 1.0;
  // Models with more registered images are not analysed (the reduced system
  // is dense, 6 rows per image).
  size_t max_images = 1000;
  int num_threads = -1;
  void Check() const;
};

struct CameraIntrinsicsUncertainty {
  camera_t camera_id = kInvalidCameraId;
  size_t num_observations = 0;
  // Per parameter, in the camera's parameter order (pixels, or the
  // parameter's own unit for distortion).
  std::vector<double> sigma;
  double principal_point_sigma_px = 0.0;  // The larger of cx's and cy's.
  double focal_sigma_percent = 0.0;       // The larger of the focal lengths', relative.
};

struct IntrinsicsUncertainty {
  std::vector<CameraIntrinsicsUncertainty> cameras;  // Cameras with observations.
  double residual_sigma_px = 0.0;                    // Per coordinate, from the weighted residuals.
  size_t num_observations = 0;
  size_t num_points = 0;
  bool computed = false;  // false: too many images or too few observations.
  double seconds = 0.0;
  const CameraIntrinsicsUncertainty* Find(camera_t camera_id) const;
};

IntrinsicsUncertainty EstimateIntrinsicsUncertainty(const IntrinsicsUncertaintyOptions& options,
                                                    const Reconstruction& model);

}  // namespace densesfm
