// `densesfm evaluate poses|points|observations|cameras|matches|model`: the paper's metrics on
// models, point clouds and match stores, as an aligned table on stdout or as JSON (--json).

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "densesfm/ba/intrinsics_uncertainty.h"
#include "densesfm/cli/commands.h"
#include "densesfm/eval/eval_json.h"
#include "densesfm/eval/intrinsics_eval.h"
#include "densesfm/eval/match_precision.h"
#include "densesfm/eval/mesh_distance.h"
#include "densesfm/eval/model_stats.h"
#include "densesfm/eval/observation_eval.h"
#include "densesfm/eval/point_cloud_eval.h"
#include "densesfm/eval/pose_auc.h"
#include "densesfm/io/colmap_model.h"
#include "densesfm/io/ply.h"
#include "densesfm/pipeline/initial_sfm.h"
#include "densesfm/util/error.h"
#include "densesfm/util/string_util.h"

namespace densesfm::cli {
namespace {

namespace fs = std::filesystem;

struct EvaluateArgs {
  std::string gt;
  std::string model;
  std::string mesh;
  std::string depth_dir;
  std::string before;
  std::string matches;
  double max_sampson_px = 2.0;
  std::string thresholds = "1,3,5,10,20";
  std::string tolerances = "0.01,0.02,0.05";
  double voxel_size = 0.01;
  bool json = false;
};

std::vector<double> ParsePositiveList(const std::string& text, const std::string& option) {
  const auto values = ParseDoubleList(text);
  if (!values || values->empty()) {
    ThrowError("{}: expected comma-separated numbers, got '{}'", option, text);
  }
  for (const double v : *values) {
    if (!(v > 0.0)) ThrowError("{}: values must be positive, got '{}'", option, text);
  }
  return *values;
}

Reconstruction ReadModelDir(const std::string& path) {
  if (!fs::is_directory(path)) ThrowError("{}: not a directory (expected a COLMAP model)", path);
  CheckColmapModelDir(path);
  return ReadColmapModel(path);
}

std::vector<Eigen::Vector3d> ReadPoints(const std::string& path) {
  if (fs::is_directory(path)) return PointCloudFromReconstruction(ReadModelDir(path)).points;
  if (!fs::is_regular_file(path)) ThrowError("{}: no such file or directory", path);
  if (ToLower(fs::path(path).extension().string()) != ".ply") {
    ThrowError("{}: expected a .ply file or a COLMAP model directory", path);
  }
  return ReadPly(path).points;
}

std::string Deg(double value) {
  return std::isfinite(value) ? fmt::format("{:.4f}", value) : std::string("inf");
}

void RunPoses(const EvaluateArgs& args) {
  PoseAucOptions options;
  options.thresholds_deg = ParsePositiveList(args.thresholds, "--thresholds");
  const Reconstruction gt = ReadModelDir(args.gt);
  if (gt.Images().size() < 2) ThrowError("{}: needs at least 2 images for pose AUC", args.gt);
  const Reconstruction estimate = ReadModelDir(args.model);
  // Scores of 0 because the names differ (a .jpg model against .png ground
  // truth) would look like a failed reconstruction.
  if (!estimate.Images().empty() &&
      std::none_of(estimate.Images().begin(), estimate.Images().end(), [&](const auto& entry) {
        return gt.FindImageWithName(entry.second.name) != nullptr;
      })) {
    ThrowError("{}: none of its {} image names is in the ground truth {} (e.g. '{}' against '{}')",
               args.model, estimate.Images().size(), args.gt,
               estimate.Images().begin()->second.name, gt.Images().begin()->second.name);
  }
  const PoseEvaluation eval = EvaluatePoses(gt, estimate, options);
  if (args.json) {
    fmt::print("{}\n", ToJson(eval, gt).dump(2));
    return;
  }
  fmt::print("Pose AUC (all GT pairs; a pair with an unregistered image has infinite error)\n");
  fmt::print("  {:<32}{} / {}\n", "registered images", eval.num_registered, eval.num_gt_images);
  fmt::print("  {:<32}{}\n", "image pairs", eval.pairs.size());
  for (size_t i = 0; i < eval.thresholds_deg.size(); ++i) {
    fmt::print("  {:<32}{:8.2f}\n", fmt::format("AUC@{:g} deg (%)", eval.thresholds_deg[i]),
               eval.auc_percent[i]);
  }
  fmt::print("  {:<32}{:>8}\n", "median rotation error (deg)", Deg(eval.median_rotation_error_deg));
  fmt::print("  {:<32}{:>8}\n", "median translation error (deg)",
             Deg(eval.median_translation_error_deg));
}

void RunPoints(const EvaluateArgs& args) {
  PointCloudEvalOptions options;
  options.tolerances = ParsePositiveList(args.tolerances, "--tolerances");
  options.voxel_size = args.voxel_size;
  if (!(options.voxel_size > 0.0) || !std::isfinite(options.voxel_size)) {
    ThrowError("--voxel-size: must be positive, got {}", options.voxel_size);
  }
  const std::vector<Eigen::Vector3d> gt = ReadPoints(args.gt);
  if (gt.empty()) ThrowError("{}: ground-truth point cloud has no points", args.gt);
  const std::vector<Eigen::Vector3d> reconstruction = ReadPoints(args.model);
  std::unique_ptr<MeshDistance> mesh;
  if (!args.mesh.empty()) {
    if (!fs::is_regular_file(args.mesh)) ThrowError("{}: no such file", args.mesh);
    mesh = std::make_unique<MeshDistance>(ReadPlyMesh(args.mesh));
  }
  const PointCloudEvaluation eval = mesh ? EvaluatePointCloud(reconstruction, gt, options, *mesh)
                                         : EvaluatePointCloud(reconstruction, gt, options);
  if (args.json) {
    fmt::print("{}\n", ToJson(eval).dump(2));
    return;
  }
  fmt::print(
      "Point cloud accuracy / completeness (ETH3D-style voxel averaging, voxel {:g};\n"
      "  NO laser-beam occlusion model: every reconstruction point counts for accuracy;\n"
      "  accuracy from the distance to the {})\n",
      options.voxel_size, mesh ? "GT mesh" : "nearest GT point");
  fmt::print("  {:<24}{}\n", "reconstruction points", eval.num_reconstruction_points);
  fmt::print("  {:<24}{}\n", "ground-truth points", eval.num_gt_points);
  fmt::print("  {:>12}{:>15}{:>19}{:>9}\n", "tolerance", "accuracy (%)", "completeness (%)",
             "F1 (%)");
  for (size_t t = 0; t < eval.tolerances.size(); ++t) {
    fmt::print("  {:>12g}{:>15.2f}{:>19.2f}{:>9.2f}\n", eval.tolerances[t],
               100.0 * eval.accuracy[t], 100.0 * eval.completeness[t], 100.0 * eval.f1[t]);
  }
}

// Depth maps DIR/<image stem>.npy of the GT model's images.
std::map<std::string, DepthMap> ReadDepthMaps(const std::string& dir, const Reconstruction& gt) {
  if (!fs::is_directory(dir))
    ThrowError("{}: not a directory (expected <image stem>.npy files)", dir);
  std::map<std::string, DepthMap> maps;
  for (const auto& [image_id, image] : gt.Images()) {
    const fs::path path = fs::path(dir) / (fs::path(image.name).stem().string() + ".npy");
    if (!fs::is_regular_file(path)) continue;
    DepthMap map = ReadDepthMapNpy(path);
    const Camera& camera = gt.CameraOf(image);
    if (map.width != static_cast<int>(camera.width) ||
        map.height != static_cast<int>(camera.height)) {
      ThrowError("{}: depth map is {}x{}, the camera of {} is {}x{}", path.string(), map.width,
                 map.height, image.name, camera.width, camera.height);
    }
    maps.emplace(image.name, std::move(map));
  }
  if (maps.empty()) ThrowError("{}: no depth map for any image of the ground truth", dir);
  return maps;
}

void PrintObservationEvaluation(const std::string& title, const ObservationEvaluation& eval) {
  fmt::print("{}\n", title);
  fmt::print("  {:<36}{}\n", "observations (tracks >= 2 views)", eval.num_observations);
  fmt::print("  {:<36}{}\n", "scored", eval.num_scored);
  fmt::print("  {:<36}{:.3f}\n", "mean error (px)", eval.mean_px);
  fmt::print("  {:<36}{:.3f}\n", "median error (px)", eval.median_px);
  for (size_t t = 0; t < eval.thresholds_px.size(); ++t) {
    fmt::print("  {:<36}{:.2f}\n", fmt::format("within {:g} px (%)", eval.thresholds_px[t]),
               100.0 * eval.fraction_within[t]);
  }
}

void RunObservations(const EvaluateArgs& args) {
  const Reconstruction gt = ReadModelDir(args.gt);
  const std::map<std::string, DepthMap> depth_maps = ReadDepthMaps(args.depth_dir, gt);
  const Reconstruction model = ReadModelDir(args.model);
  const ObservationEvaluation eval = EvaluateObservations(model, gt, depth_maps);
  std::optional<ObservationEvaluation> before_eval;
  ObservationChange change;
  if (!args.before.empty()) {
    const Reconstruction before = ReadModelDir(args.before);
    before_eval = EvaluateObservations(before, gt, depth_maps);
    change = CompareObservations(*before_eval, eval);
  }
  if (args.json) {
    nlohmann::json j = ToJson(eval);
    if (before_eval) {
      j["before"] = ToJson(*before_eval);
      j["change"] = ToJson(change);
    }
    fmt::print("{}\n", j.dump(2));
    return;
  }
  PrintObservationEvaluation(
      "Observation error against the exact correspondences of the depth maps", eval);
  if (!before_eval) return;
  PrintObservationEvaluation("The same for --before", *before_eval);
  fmt::print("Change on the {} observations in both\n", change.num_common);
  fmt::print("  {:<36}{}\n", "moved (> 0.05 px)", change.num_moved);
  fmt::print("  {:<36}{} / {}\n", "improved / worsened (> 0.05 px)", change.num_improved,
             change.num_worsened);
  fmt::print("  {:<36}{:.3f} -> {:.3f}\n", "mean error of the moved (px)",
             change.mean_before_moved_px, change.mean_after_moved_px);
  fmt::print("  {:<36}{:.3f} -> {:.3f}\n", "mean error of the others (px)",
             change.mean_before_unmoved_px, change.mean_after_unmoved_px);
}

void RunCameras(const EvaluateArgs& args) {
  const Reconstruction gt = ReadModelDir(args.gt);
  const Reconstruction estimate = ReadModelDir(args.model);
  const std::vector<CameraIntrinsicsError> errors = EvaluateIntrinsics(gt, estimate);
  if (errors.empty() && !estimate.Images().empty()) {
    ThrowError("{}: none of its {} image names is in the ground truth {}", args.model,
               estimate.Images().size(), args.gt);
  }
  const IntrinsicsUncertainty uncertainty = EstimateIntrinsicsUncertainty({}, estimate);
  if (args.json) {
    nlohmann::json j = ToJson(errors);
    for (nlohmann::json& camera : j) {
      const CameraIntrinsicsUncertainty* u = uncertainty.Find(camera["camera_id"].get<camera_t>());
      camera["sigma"] = u != nullptr ? nlohmann::json(u->sigma) : nlohmann::json();
    }
    fmt::print("{}\n", j.dump(2));
    return;
  }
  fmt::print("Intrinsics against the GT camera of the same images (estimate - GT)\n");
  for (const CameraIntrinsicsError& e : errors) {
    fmt::print("  camera {} {} against GT camera {} {}, {} images\n", e.camera_id, e.model_name,
               e.gt_camera_id, e.gt_model_name, e.num_images);
    fmt::print("    {:<40}{:+.3f} / {:+.3f} / {:+.3f}\n", "focal x / y / mean error (%)",
               e.focal_x_error_percent, e.focal_y_error_percent, e.mean_focal_error_percent);
    fmt::print("    {:<40}{:+.2f}, {:+.2f} ({:.2f})\n", "principal point error (px)",
               e.principal_point_error_px.x(), e.principal_point_error_px.y(),
               e.principal_point_error_px.norm());
    fmt::print("    {:<40}{}\n", "distortion parameters",
               e.extra_params.empty() ? std::string("none")
                                      : fmt::format("{}", fmt::join(e.extra_params, ", ")));
    fmt::print("    {:<40}{:.2f} (GT {:.2f})\n", "largest distortion in the image (px)",
               e.max_distortion_px, e.gt_max_distortion_px);
    if (const CameraIntrinsicsUncertainty* u = uncertainty.Find(e.camera_id)) {
      fmt::print("    {:<40}{}\n", "standard deviations (model's own data)",
                 fmt::format("{:.3g}", fmt::join(u->sigma, ", ")));
    }
  }
}

void RunMatches(const EvaluateArgs& args) {
  if (!fs::is_directory(args.matches)) ThrowError("{}: match store not found", args.matches);
  if (!(args.max_sampson_px > 0.0)) ThrowError("--max-sampson-px must be positive");
  const Reconstruction gt = ReadModelDir(args.gt);
  const std::vector<PairMatches> stored = ReadStoredMatches(MatchStore(args.matches));
  MatchPrecisionSummary summary = EvaluateMatchPrecision(gt, stored, args.max_sampson_px);
  if (summary.pairs.empty() && summary.num_without_gt > 0) {
    ThrowError("{}: no matched pair has both images in the ground truth {}", args.matches, args.gt);
  }
  // Least precise first: the pairs that would mislead mapping.
  std::stable_sort(summary.pairs.begin(), summary.pairs.end(),
                   [](const auto& a, const auto& b) { return a.precision < b.precision; });
  const double overall = summary.num_matches > 0 ? static_cast<double>(summary.num_correct) /
                                                       static_cast<double>(summary.num_matches)
                                                 : 0.0;
  if (args.json) {
    nlohmann::json pairs = nlohmann::json::array();
    for (const PairMatchPrecision& p : summary.pairs) {
      pairs.push_back({{"image1", p.name_a},
                       {"image2", p.name_b},
                       {"view_angle_deg", p.view_angle_deg},
                       {"matches", p.num_matches},
                       {"correct", p.num_correct},
                       {"precision", p.precision},
                       {"median_sampson_px", p.median_sampson_px}});
    }
    const nlohmann::json j = {{"max_sampson_px", summary.max_sampson_px},
                              {"matched_pairs", summary.pairs.size()},
                              {"failed_pairs", summary.num_failed},
                              {"pairs_without_gt", summary.num_without_gt},
                              {"matches", summary.num_matches},
                              {"precision", overall},
                              {"pairs_below_95_percent", summary.NumPairsBelow(0.95)},
                              {"pairs", pairs}};
    fmt::print("{}\n", j.dump(2));
    return;
  }
  fmt::print("Matches within {:g} px Sampson distance of the GT geometry\n", args.max_sampson_px);
  fmt::print("  {:<40}{} ({} failed, {} without GT)\n", "matched pairs", summary.pairs.size(),
             summary.num_failed, summary.num_without_gt);
  fmt::print("  {:<40}{} ({:.2f} % correct)\n", "matches", summary.num_matches, 100.0 * overall);
  fmt::print("  {:<40}{}\n", "pairs below 95 % correct", summary.NumPairsBelow(0.95));
  fmt::print("  {:<24}{:<24}{:>8}{:>10}{:>11}{:>12}\n", "image 1", "image 2", "angle", "matches",
             "correct %", "median px");
  for (const PairMatchPrecision& p : summary.pairs) {
    fmt::print("  {:<24}{:<24}{:>8.1f}{:>10}{:>11.2f}{:>12.3f}\n", p.name_a, p.name_b,
               p.view_angle_deg, p.num_matches, 100.0 * p.precision, p.median_sampson_px);
  }
}

void RunModel(const EvaluateArgs& args) {
  const ModelStatistics stats = ComputeModelStatistics(ReadModelDir(args.model));
  if (args.json) {
    fmt::print("{}\n", ToJson(stats).dump(2));
    return;
  }
  fmt::print("Model statistics\n");
  fmt::print("  {:<32}{}\n", "cameras", stats.num_cameras);
  fmt::print("  {:<32}{}\n", "registered images", stats.num_registered_images);
  fmt::print("  {:<32}{}\n", "points", stats.num_points3D);
  fmt::print("  {:<32}{}\n", "observations", stats.num_observations);
  fmt::print("  {:<32}{:.4f}\n", "mean track length", stats.mean_track_length);
  fmt::print("  {:<32}{:g}\n", "median track length", stats.median_track_length);
  fmt::print("  {:<32}{:.4f}\n", "mean observations per image", stats.mean_observations_per_image);
  fmt::print("  {:<32}{:.4f}\n", "mean reprojection error (px)", stats.mean_reprojection_error);
  if (!stats.track_length_histogram.empty()) {
    fmt::print("  track length histogram\n  {:>12}{:>12}\n", "length", "points");
    for (const auto& [length, count] : stats.track_length_histogram) {
      fmt::print("  {:>12}{:>12}\n", length, count);
    }
  }
  if (!stats.observations_per_image.empty()) {
    fmt::print("  observations per image\n  {:>10}  {:>12}  {}\n", "image_id", "observations",
               "name");
    for (const ImageObservationCount& image : stats.observations_per_image) {
      fmt::print("  {:>10}  {:>12}  {}\n", image.image_id, image.num_observations, image.name);
    }
  }
}

}  // namespace

void RegisterEvaluateCommand(CLI::App& app) {
  CLI::App* evaluate = app.add_subcommand("evaluate", "Evaluate poses, point clouds or a model");
  evaluate->require_subcommand(1);
  auto args = std::make_shared<EvaluateArgs>();

  CLI::App* poses = evaluate->add_subcommand(
      "poses", "Multi-view pose AUC of --model against --gt (images matched by name)");
  poses->add_option("--gt", args->gt, "Ground-truth COLMAP model directory")->required();
  poses->add_option("--model", args->model, "Estimated COLMAP model directory")->required();
  poses->add_option("--thresholds", args->thresholds, "AUC thresholds in degrees")
      ->capture_default_str();
  poses->add_flag("--json", args->json, "Print JSON instead of a table");
  poses->callback([args] { RunPoses(*args); });

  CLI::App* points = evaluate->add_subcommand(
      "points", "Accuracy/completeness of a point cloud against a GT cloud (no occlusion model)");
  points->add_option("--gt", args->gt, "Ground-truth point cloud (.ply)")->required();
  points->add_option("--model", args->model, "COLMAP model directory or .ply file")->required();
  points
      ->add_option("--mesh", args->mesh,
                   "GT mesh (.ply with faces): accuracy is the exact distance to it")
      ->check(CLI::ExistingFile);
  points->add_option("--tolerances", args->tolerances, "Distance tolerances in model units")
      ->capture_default_str();
  points->add_option("--voxel-size", args->voxel_size, "Voxel size in model units")
      ->capture_default_str();
  points->add_flag("--json", args->json, "Print JSON instead of a table");
  points->callback([args] { RunPoints(*args); });

  CLI::App* observations = evaluate->add_subcommand(
      "observations",
      "2D observation error of --model against the exact correspondences of GT depth maps");
  observations->add_option("--gt", args->gt, "Ground-truth COLMAP model (cameras and poses)")
      ->required();
  observations
      ->add_option("--depth", args->depth_dir,
                   "Folder of z-depth maps <image stem>.npy (0 = no surface)")
      ->required();
  observations->add_option("--model", args->model, "COLMAP model directory")->required();
  observations->add_option("--before", args->before,
                           "An earlier model of the same observations: also report the change");
  observations->add_flag("--json", args->json, "Print JSON instead of a table");
  observations->callback([args] { RunObservations(*args); });

  CLI::App* cameras = evaluate->add_subcommand(
      "cameras", "Focal length, principal point and distortion of --model against --gt");
  cameras->add_option("--gt", args->gt, "Ground-truth COLMAP model directory")->required();
  cameras->add_option("--model", args->model, "Estimated COLMAP model directory")->required();
  cameras->add_flag("--json", args->json, "Print JSON instead of a table");
  cameras->callback([args] { RunCameras(*args); });

  CLI::App* matches = evaluate->add_subcommand(
      "matches", "Per image pair, the share of a match store's matches that fit the GT geometry");
  matches->add_option("--gt", args->gt, "Ground-truth COLMAP model directory")->required();
  matches->add_option("--matches", args->matches, "Match store (densesfm match)")->required();
  matches
      ->add_option("--max-sampson-px", args->max_sampson_px,
                   "A match is correct within this Sampson distance (px) of the GT epipolar "
                   "geometry")
      ->capture_default_str();
  matches->add_flag("--json", args->json, "Print JSON instead of a table");
  matches->callback([args] { RunMatches(*args); });

  CLI::App* model = evaluate->add_subcommand("model", "Statistics of a COLMAP model");
  model->add_option("--model", args->model, "COLMAP model directory")->required();
  model->add_flag("--json", args->json, "Print JSON instead of a table");
  model->callback([args] { RunModel(*args); });
}

}  // namespace densesfm::cli
