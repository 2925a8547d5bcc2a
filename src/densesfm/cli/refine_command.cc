// `densesfm refine`: iterative multi-view keypoint refinement and bundle
// adjustment (paper §3.3) of a COLMAP model, written as a binary model.

#include <filesystem>
#include <memory>
#include <string>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "densesfm/cli/commands.h"
#include "densesfm/io/colmap_model.h"
#include "densesfm/pipeline/image_list.h"
#include "densesfm/pipeline/initial_sfm.h"
#include "densesfm/pipeline/reconstruct.h"
#include "densesfm/refinement/refinement_loop.h"
#include "densesfm/refinement/sharded_refinement.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/progress.h"
#include "densesfm/util/shard.h"

namespace densesfm::cli {
namespace {

namespace fs = std::filesystem;

struct RefineArgs {
  std::string images;
  std::string model;
  std::string output;
  std::string features = "daisy";
  std::string matches;  // Match store: re-register images without a pose.
  std::string shard;    // "I/N": refine one block of the first iteration's tracks.
  std::string chunks;   // Folder of the shards' chunk files.
  bool no_bundle_adjustment = false;
  IterativeRefinementOptions options;
};

nlohmann::json StatsJson(const LoopStatistics& s) {
  return {{"num_points", s.num_points},
          {"num_observations", s.num_observations},
          {"mean_reprojection_error", s.mean_reprojection_error}};
}

void RunRefine(RefineArgs& args) {
  IterativeRefinementOptions& options = args.options;
  options.refinement.features.type = FeatureMapTypeFromName(args.features);
  options.run_bundle_adjustment = !args.no_bundle_adjustment;
  options.bundle_adjustment.num_threads = options.refinement.num_threads;
  options.polish.num_threads = options.ray.num_threads = options.refinement.num_threads;
  options.Check();
  if (!fs::is_directory(args.images)) ThrowError("{}: image directory does not exist", args.images);
  CheckColmapModelDir(args.model);
  if (args.shard.empty() && args.output.empty()) ThrowError("--output is required");
  if (!args.shard.empty() && args.chunks.empty()) ThrowError("--shard needs --chunks");
  Reconstruction model = ReadColmapModel(args.model);
  // Checked before the long first iteration; the store is read after it.
  std::vector<ListedImage> listed_images;
  if (!args.matches.empty()) {
    if (!fs::is_directory(args.matches)) {
      ThrowError("{}: match store directory does not exist", args.matches);
    }
    const ImageListResult listing = ListInputImages(args.images);
    for (const std::string& warning : listing.warnings) spdlog::warn("{}", warning);
    listed_images = listing.images;
  }
  const fs::path images_dir(args.images);
  const ImageLoader loader = [&](image_t image_id) {
    const fs::path path = images_dir / model.GetImage(image_id).name;
    if (!fs::is_regular_file(path)) ThrowError("{}: image of the model not found", path.string());
    cv::Mat image = cv::imread(path.string(), cv::IMREAD_GRAYSCALE);
    if (image.empty()) ThrowError("{}: cannot read the image", path.string());
    return image;
  };

  if (!args.shard.empty()) {
    const Shard shard = ParseShard(args.shard, "--shard");
    const TrackShardResult result = WriteTrackShard(options, loader, model, shard, args.chunks);
    fmt::print("track shard {}: {}\n", shard.ToString(), result.report);
    return;
  }
  int num_shards = 0;
  const TrackSteps track_steps =
      args.chunks.empty() ? TrackSteps{}
                          : TrackStepsFromChunks(options, args.chunks, loader, &num_shards);
  if (!args.chunks.empty()) {
    if (num_shards == 0) ThrowError("{}: no track shard chunks (refine --shard)", args.chunks);
    fmt::print("iteration 1: tracks from {} shards in {}\n", num_shards, args.chunks);
  }

  size_t num_tracks = 0;
  for (const auto& [point_id, point] : model.Points3D()) num_tracks += point.track.size() >= 2;
  std::unique_ptr<ProgressBar> bar;
  int iteration = 0;
  const RefinementProgress progress = [&](size_t done, size_t total) {
    if (!bar) bar = std::make_unique<ProgressBar>(fmt::format("refine {}", iteration + 1), total);
    bar->Tick(done - bar->done());
  };
  nlohmann::json reregistration;
  const IterationCallback on_iteration = [&](int i, const IterationSummary& summary) {
    if (bar) bar->Finish();
    bar.reset();
    fmt::print("iteration {}: {}\n", i + 1, summary.Report());
    iteration = i + 1;
    // As reconstruct does: after the first iteration.
    if (i == 0 && !args.matches.empty() && !options.known_poses) {
      // Adjusted right away: there may be no next iteration.
      const BundleAdjustmentOptions ba = options.BundleAdjustmentForIteration(0);
      reregistration = ReregistrationJson(ReregisterAndAdjust(
          {}, args.images, listed_images,
          [&] { return ReadStoredMatches(MatchStore(args.matches)); },
          options.run_bundle_adjustment ? &ba : nullptr, &model));
    }
  };
  fmt::print("before: {} ({} tracks)\n", ComputeLoopStatistics(model).Report(), num_tracks);
  const IterativeRefinementSummary summary =
      RunIterativeRefinement(options, loader, &model, progress, on_iteration, track_steps);

  nlohmann::json iterations = nlohmann::json::array();
  for (const IterationSummary& it : summary.iterations) {
    iterations.push_back({{"model", StatsJson(it.after)},
                          {"num_tracks", it.refinement.num_tracks},
                          {"tracks_per_second", it.refinement.TracksPerSecond()},
                          {"match_seconds", it.refinement.match_seconds},
                          {"mean_movement_px", it.refinement.mean_movement_px},
                          {"num_observations_moved", it.refinement.num_observations_moved},
                          {"num_retriangulated", it.num_retriangulated},
                          {"ba_rounds", it.num_refiner_rounds},
                          {"ba_seconds", it.bundle_adjustment_seconds},
                          {"polish_aligned", it.polish.num_aligned},
                          {"polish_queries", it.polish.num_queries},
                          {"polish_mean_shift_px", it.polish.mean_shift_px},
                          {"ray_refinement", RayRefinementJson(it.ray)}});
  }
  const nlohmann::json json = {{"known_poses", options.known_poses},
                               {"feature_seconds", summary.feature_seconds},
                               {"feature_bytes", summary.feature_bytes},
                               {"before", StatsJson(summary.before)},
                               {"iterations", iterations},
                               {"reregistration", reregistration}};
  WriteFolderAtomically(args.output, [&](const fs::path& temp) {
    WriteColmapModel(model, temp, ModelFormat::kBinary);
    WriteFileAtomically(temp / "refine_summary.json", json.dump(2) + "\n");
  });
  fmt::print("wrote {}\n", args.output);
}

}  // namespace

void RegisterRefineCommand(CLI::App& app) {
  auto args = std::make_shared<RefineArgs>();
  IterativeRefinementOptions& o = args->options;
  CLI::App* cmd = app.add_subcommand(
      "refine", "Iterative SfM refinement: multi-view kernelized keypoint matching + BA");
  cmd->add_option("--images", args->images, "Image directory")->required();
  cmd->add_option("--model", args->model, "Input COLMAP model (binary or text)")->required();
  cmd->add_option("--output", args->output,
                  "Output directory for the binary model (required unless --shard)");
  cmd->add_option("--iterations", o.num_iterations, "Refinement iterations")->capture_default_str();
  cmd->add_flag("--known-poses", o.known_poses, "Keep poses and intrinsics fixed (points only)");
  cmd->add_option("--threads", o.refinement.num_threads, "Threads (-1: all)")
      ->capture_default_str();
  cmd->add_option("--features", args->features, "daisy, local_jet or intensity_gradient")
      ->capture_default_str();
  cmd->add_flag("--no-ba", args->no_bundle_adjustment, "Refine keypoints only");
  cmd->add_option("--matches", args->matches,
                  "Match store (densesfm match): register images without a pose after "
                  "iteration 1");
  cmd->add_option("--shard", args->shard,
                  "I/N (0-based): refine the I-th of N blocks of the first iteration's tracks "
                  "into a chunk in --chunks, then stop (no model is written)");
  cmd->add_option("--chunks", args->chunks,
                  "Folder of track shard chunks: with --shard, where the chunk goes; without, "
                  "the first iteration's tracks come from its chunks (missing shards are "
                  "refined here)");
  cmd->add_flag(
      "--no-track-refinement", [&o](int64_t) { o.refine_tracks = o.ray_refinement = false; },
      "Bundle adjustment and filter only (ablation)");
  cmd->add_option("--kernel-refinement", o.refine_tracks,
                  "Refine tracks with the multi-view kernelized matcher (the paper's)")
      ->capture_default_str();
  cmd->add_option("--search-windows", o.search_windows,
                  "Query search window per iteration (px, odd; last one repeats)")
      ->capture_default_str();
  cmd->add_option("--reference-windows", o.reference_windows,
                  "Reference candidate window per iteration (px, odd; last one repeats)")
      ->capture_default_str();
  cmd->add_option("--feature-sigma", o.refinement.features.base_sigma,
                  "Base scale of the feature maps in pixels")
      ->capture_default_str();
  cmd->add_option("--feature-max-image-size", o.refinement.features.max_image_size,
                  "Describe images downscaled to this longest side (px; 0: full size)")
      ->capture_default_str();
  CLI::Option* principal_point =
      cmd->add_flag("--refine-principal-point", o.bundle_adjustment.refine_principal_point,
                    "Also refine the principal point in bundle adjustment");
  cmd->add_flag("--refine-aspect-ratio", o.bundle_adjustment.refine_aspect_ratio,
                "Refine fx and fy independently in bundle adjustment (cameras that have both)");
  cmd->add_option("--principal-point-prior", o.bundle_adjustment.principal_point_prior_px,
                  "Std. dev. (px) of the principal point's prior toward the image centre")
      ->capture_default_str();
  cmd->add_flag(
         "--fix-intrinsics", [&o](int64_t) { o.bundle_adjustment.FixIntrinsics(); },
         "Keep every camera's intrinsics as in --model (poses and points move)")
      ->excludes(principal_point);
  cmd->add_option("--min-confidence", o.refinement.min_confidence,
                  "Queries matched with a lower confidence keep their keypoint")
      ->capture_default_str();
  cmd->add_option("--max-projection-distance", o.refinement.max_distance_to_projection_px,
                  "Refined keypoints farther (px) from the point's projection keep their xy "
                  "(0: no limit)")
      ->capture_default_str();
  cmd->add_option("--max-inconsistency", o.refinement.max_track_inconsistency_px,
                  "Refined keypoints reprojecting farther (px) from the re-triangulated track "
                  "keep their xy (0: off)")
      ->capture_default_str();
  cmd->add_option("--photometric-polish", o.photometric_polish,
                  "Align each query to its track's reference photometrically after matching")
      ->capture_default_str();
  cmd->add_option("--ray-refinement", o.ray_refinement,
                  "Refine each track's depth along its reference ray photometrically and use its "
                  "projections as keypoints")
      ->capture_default_str();
  cmd->add_option("--ray-patch-radius", o.ray.patch_radius,
                  "Ray refinement: reference patch radius (px)")
      ->capture_default_str();
  cmd->add_option("--ray-search-range", o.ray.search_range_px,
                  "Ray refinement: depths searched, as the largest move in any view (px)")
      ->capture_default_str();
  cmd->add_option("--ray-min-score", o.ray.min_score,
                  "Ray refinement: mean ZNCC a refined track needs")
      ->capture_default_str();
  cmd->add_option("--ray-min-peak-margin", o.ray.min_peak_margin,
                  "Ray refinement: a rival score peak within this of the best makes the track "
                  "ambiguous (0: off)")
      ->capture_default_str();
  cmd->add_option("--ray-delete-inconsistent", o.ray.delete_inconsistent,
                  "Ray refinement: delete tracks that correlate at no depth in range")
      ->capture_default_str();
  cmd->add_option("--ray-project-keypoints", o.ray.project_keypoints,
                  "Ray refinement: keypoints are the refined point's projections (else each "
                  "view's own 2-D measurement around it)")
      ->capture_default_str();
  cmd->add_option("--ray-measure-keypoints", o.ray.measure_keypoints,
                  "Ray refinement without projection: measure each view's keypoint around the "
                  "refined point's projection (else keep it where it is)")
      ->capture_default_str();
  cmd->add_option("--ray-measure-step", o.ray.measure_step_px,
                  "Ray refinement: grid step of each view's 2-D measurement (px)")
      ->capture_default_str();
  cmd->add_option("--ray-delete-flat", o.ray.delete_flat,
                  "Ray refinement: delete tracks whose reference patch is flat")
      ->capture_default_str();
  cmd->add_option("--polish-max-shift", o.polish.max_shift_px,
                  "Largest photometric move (px at the polish resolution)")
      ->capture_default_str();
  cmd->add_option("--polish-max-image-size", o.polish.max_image_size,
                  "Polish on images downscaled to this longest side (px; 0: full size)")
      ->capture_default_str();
  cmd->callback([args] { RunRefine(*args); });
}

}  // namespace densesfm::cli
