#include "densesfm/eval/eval_json.h"

#include <cmath>

namespace densesfm {
namespace {

nlohmann::json Number(double value) {
  return std::isfinite(value) ? nlohmann::json(value) : nlohmann::json(nullptr);
}

}  // namespace

nlohmann::json ToJson(const PoseEvaluation& evaluation, const Reconstruction& gt,
                      bool include_pairs) {
  nlohmann::json j;
  j["num_gt_images"] = evaluation.num_gt_images;
  j["num_registered"] = evaluation.num_registered;
  j["num_pairs"] = evaluation.pairs.size();
  nlohmann::json auc = nlohmann::json::array();
  for (size_t i = 0; i < evaluation.thresholds_deg.size(); ++i) {
    auc.push_back({{"threshold_deg", evaluation.thresholds_deg[i]},
                   {"auc_percent", evaluation.auc_percent[i]}});
  }
  j["auc"] = auc;
  j["median_rotation_error_deg"] = Number(evaluation.median_rotation_error_deg);
  j["median_translation_error_deg"] = Number(evaluation.median_translation_error_deg);
  j["median_error_deg"] = Number(evaluation.median_error_deg);
  if (include_pairs) {
    nlohmann::json pairs = nlohmann::json::array();
    for (const PairPoseError& p : evaluation.pairs) {
      pairs.push_back({{"image1", gt.GetImage(p.gt_image_id1).name},
                       {"image2", gt.GetImage(p.gt_image_id2).name},
                       {"registered", p.registered},
                       {"rotation_error_deg", Number(p.rotation_error_deg)},
                       {"translation_error_deg", Number(p.translation_error_deg)},
                       {"error_deg", Number(p.error_deg)}});
    }
    j["pairs"] = pairs;
  }
  return j;
}

nlohmann::json ToJson(const PointCloudEvaluation& evaluation) {
  nlohmann::json j;
  j["occlusion_model"] = false;  // See point_cloud_eval.h: unlike ETH3D.
  j["note"] = "no laser-beam occlusion model: every reconstruction point counts for accuracy";
  j["accuracy_to"] = evaluation.accuracy_to_mesh ? "mesh" : "gt points";
  j["num_reconstruction_points"] = evaluation.num_reconstruction_points;
  j["num_gt_points"] = evaluation.num_gt_points;
  j["num_reconstruction_cells"] = evaluation.num_reconstruction_cells;
  j["num_gt_cells"] = evaluation.num_gt_cells;
  j["tolerances"] = evaluation.tolerances;
  j["accuracy"] = evaluation.accuracy;
  j["completeness"] = evaluation.completeness;
  j["f1"] = evaluation.f1;
  return j;
}

nlohmann::json ToJson(const ObservationEvaluation& evaluation) {
  nlohmann::json j;
  j["num_observations"] = evaluation.num_observations;
  j["num_scored"] = evaluation.num_scored;
  j["mean_px"] = Number(evaluation.mean_px);
  j["median_px"] = Number(evaluation.median_px);
  j["thresholds_px"] = evaluation.thresholds_px;
  j["fraction_within"] = evaluation.fraction_within;
  return j;
}

nlohmann::json ToJson(const ObservationChange& change) {
  return {{"num_common", change.num_common},
          {"num_moved", change.num_moved},
          {"num_improved", change.num_improved},
          {"num_worsened", change.num_worsened},
          {"mean_before_moved_px", change.mean_before_moved_px},
          {"mean_after_moved_px", change.mean_after_moved_px},
          {"mean_before_unmoved_px", change.mean_before_unmoved_px},
          {"mean_after_unmoved_px", change.mean_after_unmoved_px}};
}

nlohmann::json ToJson(const ModelStatistics& stats) {
  nlohmann::json j;
  j["num_cameras"] = stats.num_cameras;
  j["num_registered_images"] = stats.num_registered_images;
  j["num_points3D"] = stats.num_points3D;
  j["num_observations"] = stats.num_observations;
  j["mean_track_length"] = stats.mean_track_length;
  j["median_track_length"] = stats.median_track_length;
  nlohmann::json histogram = nlohmann::json::object();
  for (const auto& [length, count] : stats.track_length_histogram) {
    histogram[std::to_string(length)] = count;
  }
  j["track_length_histogram"] = histogram;
  j["mean_reprojection_error"] = Number(stats.mean_reprojection_error);
  j["mean_observations_per_image"] = stats.mean_observations_per_image;
  nlohmann::json images = nlohmann::json::array();
  for (const ImageObservationCount& image : stats.observations_per_image) {
    images.push_back({{"image_id", image.image_id},
                      {"name", image.name},
                      {"num_observations", image.num_observations},
                      {"num_points2D", image.num_points2D}});
  }
  j["observations_per_image"] = images;
  return j;
}

nlohmann::json ToJson(const std::vector<CameraIntrinsicsError>& errors) {
  nlohmann::json j = nlohmann::json::array();
  for (const CameraIntrinsicsError& e : errors) {
    j.push_back({{"camera_id", e.camera_id},
                 {"model", e.model_name},
                 {"gt_camera_id", e.gt_camera_id},
                 {"gt_model", e.gt_model_name},
                 {"num_images", e.num_images},
                 {"focal_x_error_percent", e.focal_x_error_percent},
                 {"focal_y_error_percent", e.focal_y_error_percent},
                 {"mean_focal_error_percent", e.mean_focal_error_percent},
                 {"principal_point_error_px",
                  {e.principal_point_error_px.x(), e.principal_point_error_px.y()}},
                 {"principal_point_error_norm_px", e.principal_point_error_px.norm()},
                 {"extra_params", e.extra_params},
                 {"max_distortion_px", e.max_distortion_px},
                 {"gt_max_distortion_px", e.gt_max_distortion_px}});
  }
  return j;
}

}  // namespace densesfm
