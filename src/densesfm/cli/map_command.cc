// `densesfm map`: initial SfM from a match store (coarse COLMAP poses or
// known poses, raw-match triangulation, bundle adjustment) into a COLMAP
// binary model.

#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "densesfm/cli/commands.h"
#include "densesfm/io/colmap_model.h"
#include "densesfm/pipeline/image_list.h"
#include "densesfm/pipeline/initial_sfm.h"
#include "densesfm/pipeline/pose_guided_matching.h"
#include "densesfm/pipeline/reconstruct.h"
#include "densesfm/pipeline/sparse_rescue.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/string_util.h"

namespace densesfm::cli {
namespace {

namespace fs = std::filesystem;

struct MapArgs {
  std::string images;
  std::string matches;
  std::string output;
  std::string known_poses;
  std::string work_dir;
  std::string camera_params;
  bool single_camera = false;
  bool camera_per_image = false;
  bool rescue = true;
  bool pose_guided = true;
  InitialSfmOptions options;
};

nlohmann::json SummaryJson(const InitialSfmSummary& s) {
  const InitialSfmTimings& t = s.timings;
  return {{"known_poses", s.known_poses},
          {"num_input_images", s.num_input_images},
          {"num_pairs", s.num_pairs},
          {"num_matches", s.num_matches},
          {"num_registered_images", s.num_registered_images},
          {"unregistered_images", s.unregistered_images},
          {"mapping_first_pass_registered", s.mapping_first_pass_registered},
          {"mapping_fixed_intrinsics_retry", s.mapping_fixed_intrinsics_retry},
          {"num_tracks", s.num_tracks},
          {"num_triangulated_points", s.num_triangulated_points},
          {"num_points", s.num_points},
          {"num_observations", s.num_observations},
          {"mean_track_length", s.mean_track_length},
          {"mean_reprojection_error", s.mean_reprojection_error},
          {"cameras", CameraFocalPriorsJson(s.focal_priors)},
          {"ba", s.ba.Report()},
          {"ba_rounds", s.ba_rounds},
          {"seconds",
           {{"read_matches", t.read_matches_seconds},
            {"mapping", t.mapping_seconds},
            {"tracks", t.tracks_seconds},
            {"triangulation", t.triangulation_seconds},
            {"ba", t.ba_seconds},
            {"colors", t.colors_seconds},
            {"total", t.total_seconds}}}};
}

void RunMap(MapArgs& args) {
  InitialSfmOptions& options = args.options;
  if (!args.camera_params.empty()) {
    const auto params = ParseDoubleList(args.camera_params);
    if (!params)
      ThrowError("--camera-params '{}': expected comma-separated numbers", args.camera_params);
    options.camera.camera_params = *params;
  }
  if (args.single_camera) options.camera.sharing = CameraSetupOptions::Sharing::kSingle;
  if (args.camera_per_image) options.camera.sharing = CameraSetupOptions::Sharing::kPerImage;
  if (options.fix_intrinsics && options.camera.camera_params.empty() && args.known_poses.empty()) {
    ThrowError("--fix-intrinsics needs --camera-params (or --known-poses)");
  }
  // In known-pose mode the model's intrinsics are fixed unless asked otherwise.
  if (!args.known_poses.empty()) options.fix_intrinsics = false;
  options.Check();
  if (!fs::is_directory(args.images)) ThrowError("{}: image directory does not exist", args.images);
  if (!fs::is_directory(args.matches))
    ThrowError("{}: match directory does not exist", args.matches);
  std::optional<Reconstruction> known;
  if (!args.known_poses.empty()) {
    CheckColmapModelDir(args.known_poses);
    known = ReadColmapModel(args.known_poses);
  }
  const std::vector<PairMatches> matches = ReadStoredMatches(MatchStore(args.matches));
  if (matches.empty()) ThrowError("{}: no successful pair in the match store", args.matches);

  const fs::path output = fs::absolute(args.output).lexically_normal();
  const bool own_work_dir = args.work_dir.empty();
  const fs::path work_dir =
      own_work_dir ? fs::path(output.string() + ".work") : fs::path(args.work_dir);
  InitialSfmResult result = RunInitialSfm(options, args.images, matches, known, work_dir);
  // SIFT and EpiPM as the matching stage's defaults.
  MatchingOptions matching;
  matching.max_image_size = options.matching_max_image_size;
  if (options.num_threads > 0) matching.num_threads = options.num_threads;
  nlohmann::json rescue, pose_guided;
  if (args.rescue && !known && !result.summary.unregistered_images.empty()) {
    rescue = SparseRescueJson(RescueInitialModel({}, matching, args.images,
                                                 ListInputImages(args.images).images, &result));
  }
  if (args.pose_guided) {
    const PoseGuidedSummary p = MatchPoseGuidedPairs(PoseGuidedMatchingOptions{}, matching, options,
                                                     args.images, matches, work_dir, &result);
    fmt::print("{}\n", p.Report());
    pose_guided = PoseGuidedJson(p);
  }
  nlohmann::json summary = SummaryJson(result.summary);
  if (result.summary.merging.num_models > 0) {
    summary["model_merging"] = ModelMergingJson(result.summary.merging);
  }
  if (!rescue.is_null()) summary["rescue"] = std::move(rescue);
  if (!pose_guided.is_null()) summary["pose_guided_matching"] = std::move(pose_guided);

  WriteFolderAtomically(output, [&](const fs::path& temp) {
    WriteColmapModel(result.model, temp, ModelFormat::kBinary);
    WriteColmapModel(result.coarse_model, temp / "coarse", ModelFormat::kBinary);
    WriteFileAtomically(temp / "summary.json", summary.dump(2) + "\n");
    if (fs::exists(work_dir / "colmap.log")) {
      CreateDirectories(temp / "logs");
      fs::copy_file(work_dir / "colmap.log", temp / "logs" / "colmap.log");
    }
  });
  // COLMAP's database can be large; its log was kept under logs/.
  if (own_work_dir) fs::remove_all(work_dir);
  fmt::print("{}\nwrote {} (coarse model in {})\n", result.summary.Report(), output.string(),
             (output / "coarse").string());
}

}  // namespace

void RegisterMapCommand(CLI::App& app) {
  auto args = std::make_shared<MapArgs>();
  CLI::App* cmd = app.add_subcommand(
      "map", "Initial SfM: coarse poses (COLMAP) or known poses, triangulation of raw matches, BA");
  cmd->add_option("--images", args->images, "Image directory")->required();
  cmd->add_option("--matches", args->matches, "Match store directory (densesfm match)")->required();
  cmd->add_option("--output", args->output,
                  "Output COLMAP binary model directory (coarse/ and logs/ inside)")
      ->required();
  cmd->add_option("--known-poses", args->known_poses,
                  "COLMAP model with poses and intrinsics: skip mapping, keep poses fixed");
  cmd->add_option("--work-dir", args->work_dir,
                  "Keep COLMAP's database and log here (default: OUTPUT.work, removed on success)");
  InitialSfmOptions& o = args->options;
  cmd->add_option("--camera-model", o.camera.camera_model, "COLMAP camera model")
      ->capture_default_str();
  cmd->add_option("--camera-params", args->camera_params,
                  "Intrinsics, comma-separated in the model's order: the starting value, "
                  "refined unless --fix-intrinsics");
  auto* single = cmd->add_flag("--single-camera", args->single_camera, "One camera for all images");
  auto* per_image =
      cmd->add_flag("--camera-per-image", args->camera_per_image, "One camera per image");
  single->excludes(per_image);
  cmd->add_flag("--fix-intrinsics", o.fix_intrinsics, "Keep --camera-params fixed");
  cmd->add_flag("--refine-intrinsics", o.refine_intrinsics_known,
                "With --known-poses: refine the model's intrinsics too");
  cmd->add_option("--ba-rounds", o.ba_rounds, "Bundle adjustment + filter rounds")
      ->capture_default_str();
  cmd->add_option("--max-image-size", o.matching_max_image_size,
                  "Matching resolution the matches were computed at (densesfm match)")
      ->capture_default_str();
  cmd->add_option("--quantization-radius", o.mapping.quantization_radius,
                  "Snap radius for COLMAP at the matching resolution (px)")
      ->capture_default_str();
  cmd->add_option("--min-tri-angle", o.triangulation.min_tri_angle_deg,
                  "Minimum triangulation angle (degrees)")
      ->capture_default_str();
  cmd->add_option("--filter-max-error", o.ba.filter_max_reproj_error,
                  "Drop observations above this reprojection error after BA (px)")
      ->capture_default_str();
  cmd->add_option("--refine-principal-point", o.ba.refine_principal_point,
                  "Refine the principal point in bundle adjustment (unless intrinsics are fixed)")
      ->capture_default_str();
  cmd->add_option("--principal-point-prior", o.ba.principal_point_prior_px,
                  "Std. dev. (px) of its prior toward the image centre (0: none)")
      ->capture_default_str();
  cmd->add_option("--rescue", args->rescue,
                  "Unknown poses: register images the mapper left out by PnP on their SIFT "
                  "matches lifted through the model (1/0)")
      ->capture_default_str();
  cmd->add_option("--pose-guided", args->pose_guided,
                  "Match overlapping registered pairs without matches along the model's "
                  "epipolar lines, then triangulate and adjust again (1/0)")
      ->capture_default_str();
  cmd->add_option("--threads", o.num_threads,
                  "Threads of Ceres and the rescue (-1: all; COLMAP runs on one)")
      ->capture_default_str();
  cmd->callback([args] { RunMap(*args); });
}

}  // namespace densesfm::cli
