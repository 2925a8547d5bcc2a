#include "densesfm/eval/pose_auc.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "densesfm/util/error.h"
#include "densesfm/util/median.h"

namespace densesfm {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

double RadToDeg(double rad) { return rad * 180.0 / M_PI; }

}  // namespace

void PoseAucOptions::Check() const {
  DENSESFM_CHECK_OPTION("pose AUC", !thresholds_deg.empty());
  for (const double t : thresholds_deg) {
    DENSESFM_CHECK_OPTION("pose AUC", std::isfinite(t) && t > 0.0);
  }
}

double RotationErrorDeg(const Eigen::Quaterniond& r_a, const Eigen::Quaterniond& r_b) {
  // Equals degrees(arccos((tr(R_a^T R_b) - 1) / 2)), but atan2 stays accurate
  // near zero where arccos loses half the digits.
  const Eigen::Quaterniond d = r_a.normalized().conjugate() * r_b.normalized();
  return RadToDeg(2.0 * std::atan2(d.vec().norm(), std::abs(d.w())));
}

double AngleBetweenDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  if (a.squaredNorm() == 0.0 || b.squaredNorm() == 0.0) return kInf;  // No direction.
  return RadToDeg(std::atan2(a.cross(b).norm(), a.dot(b)));
}

Rigid3d RelativePose(const Rigid3d& cam1_from_world, const Rigid3d& cam2_from_world) {
  // ΔR = R2 R1^T, Δt = t2 − ΔR t1.
  const Eigen::Quaterniond dr = (cam2_from_world.rotation * cam1_from_world.rotation.conjugate());
  return Rigid3d(dr, cam2_from_world.translation - dr * cam1_from_world.translation);
}

double PoseAuc(std::vector<double> errors, double threshold) {
  if (errors.empty()) return 0.0;
  for (double& e : errors) {
    if (std::isnan(e)) e = kInf;
  }
  std::sort(errors.begin(), errors.end());
  const double n = static_cast<double>(errors.size());
  double area = 0.0;
  double prev_error = 0.0, prev_recall = 0.0;
  for (size_t k = 0; k < errors.size() && errors[k] < threshold; ++k) {
    const double recall = static_cast<double>(k + 1) / n;
    area += 0.5 * (errors[k] - prev_error) * (prev_recall + recall);
    prev_error = errors[k];
    prev_recall = recall;
  }
  // Closing segment at the last recall below the threshold.
  area += (threshold - prev_error) * prev_recall;
  return area / threshold;
}

PoseEvaluation EvaluatePoses(const Reconstruction& gt, const Reconstruction& estimate,
                             const PoseAucOptions& options) {
  options.Check();
  PoseEvaluation result;
  result.thresholds_deg = options.thresholds_deg;
  result.num_gt_images = gt.Images().size();

  std::vector<const Image*> gt_images;
  std::vector<const Image*> est_images;  // nullptr when not registered.
  for (const auto& [id, image] : gt.Images()) {
    gt_images.push_back(&image);
    est_images.push_back(estimate.FindImageWithName(image.name));
    if (est_images.back() != nullptr) ++result.num_registered;
  }

  std::vector<double> errors, rot_errors, trans_errors, registered_errors;
  for (size_t i = 0; i < gt_images.size(); ++i) {
    for (size_t j = i + 1; j < gt_images.size(); ++j) {
      PairPoseError pair;
      pair.gt_image_id1 = gt_images[i]->image_id;
      pair.gt_image_id2 = gt_images[j]->image_id;
      pair.registered = est_images[i] != nullptr && est_images[j] != nullptr;
      if (pair.registered) {
        const Rigid3d rel_gt =
            RelativePose(gt_images[i]->cam_from_world, gt_images[j]->cam_from_world);
        const Rigid3d rel_est =
            RelativePose(est_images[i]->cam_from_world, est_images[j]->cam_from_world);
        pair.rotation_error_deg = RotationErrorDeg(rel_est.rotation, rel_gt.rotation);
        pair.translation_error_deg = AngleBetweenDeg(rel_est.translation, rel_gt.translation);
        pair.error_deg = std::max(pair.rotation_error_deg, pair.translation_error_deg);
        rot_errors.push_back(pair.rotation_error_deg);
        trans_errors.push_back(pair.translation_error_deg);
        registered_errors.push_back(pair.error_deg);
      } else {
        pair.rotation_error_deg = pair.translation_error_deg = pair.error_deg = kInf;
      }
      errors.push_back(pair.error_deg);
      result.pairs.push_back(pair);
    }
  }

  for (const double t : options.thresholds_deg) {
    result.auc_percent.push_back(100.0 * PoseAuc(errors, t));
  }
  result.median_rotation_error_deg = Median(rot_errors);
  result.median_translation_error_deg = Median(trans_errors);
  result.median_error_deg = Median(registered_errors);
  return result;
}

}  // namespace densesfm
