#pragma once
// Multi-view pose AUC (paper §4.4, the DFSfM protocol; docs/DESIGN.md, "Evaluation").
// Every pair of GT images is scored by the larger of its relative rotation and
// relative translation-direction errors; images are matched by name, and a
// pair with an image missing from the estimate scores +inf but still counts.
// Relative poses make the metric gauge-free, so no alignment is needed.

#include <string>
#include <vector>

#include "densesfm/scene/reconstruction.h"

namespace densesfm {

struct PoseAucOptions {
  std::vector<double> thresholds_deg = {1.0, 3.0, 5.0, 10.0, 20.0};
  void Check() const;
};

struct PairPoseError {
  image_t gt_image_id1 = kInvalidImageId;
  image_t gt_image_id2 = kInvalidImageId;
  bool registered = false;  // Both images are in the estimate.
  double rotation_error_deg = 0.0;
  double translation_error_deg = 0.0;
  double error_deg = 0.0;  // max of the two; +inf when not registered.
};

struct PoseEvaluation {
  size_t num_gt_images = 0;
  size_t num_registered = 0;         // GT images found (by name) in the estimate.
  std::vector<PairPoseError> pairs;  // All C(N,2) GT pairs, ids ascending.
  std::vector<double> thresholds_deg;
  std::vector<double> auc_percent;  // One per threshold, 0..100.
  // Medians over registered pairs only; +inf when there are none.
  double median_rotation_error_deg = 0.0;
  double median_translation_error_deg = 0.0;
  double median_error_deg = 0.0;
};

// Rotation angle of r_a^T r_b in degrees.
double RotationErrorDeg(const Eigen::Quaterniond& r_a, const Eigen::Quaterniond& r_b);
// Angle between two vectors in degrees (sign kept: 0..180); +inf if either is zero.
double AngleBetweenDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b);
// Relative pose cam2_from_cam1 = cam2_from_world * world_from_cam1.
Rigid3d RelativePose(const Rigid3d& cam1_from_world, const Rigid3d& cam2_from_world);

// AUC of the recall-error curve up to `threshold` as a fraction 0..1: sorted
// errors with recall k/n, the point (0,0) prepended, cut at the threshold,
// trapezoid rule, divided by the threshold. Empty input gives 0; NaN counts
// as +inf.
double PoseAuc(std::vector<double> errors, double threshold);

PoseEvaluation EvaluatePoses(const Reconstruction& gt, const Reconstruction& estimate,
                             const PoseAucOptions& options = {});

}  // namespace densesfm
