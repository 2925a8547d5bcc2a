// `densesfm reconstruct`: the whole pipeline (matching -> initial SfM -> track
// extension -> refinement x2) from a photo folder into a resumable output
// folder. Command-line options override --config, which overrides defaults.

#include <filesystem>
#include <memory>
#include <string>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include "densesfm/cli/commands.h"
#include "densesfm/pipeline/pipeline_config.h"
#include "densesfm/pipeline/reconstruct.h"
#include "densesfm/util/error.h"
#include "densesfm/util/shard.h"
#include "densesfm/util/string_util.h"
#include "densesfm/version.h"

namespace densesfm::cli {
namespace {

struct ReconstructArgs {
  std::string images;
  std::string output;
  std::string known_poses;
  std::string match_store;
  std::string config_file;
  std::string preset;
  bool print_config = false;
  bool resume = false;
  bool overwrite = false;
  std::string stop_after;
  std::string refine_shard;
  // Overrides; applied only when given (CLI11 counts them).
  std::string camera_model;
  std::string camera_params;
  bool single_camera = false;
  bool fix_intrinsics = false;
  std::string matcher;
  std::string pair_selection;
  int max_image_size = 0;
  int threads = -1;
  uint64_t seed = 0;
  bool skip_extension = false;
  int refine_iterations = 0;
  std::string command_line;
};

struct Given {
  CLI::Option* camera_model;
  CLI::Option* camera_params;
  CLI::Option* matcher;
  CLI::Option* pair_selection;
  CLI::Option* max_image_size;
  CLI::Option* threads;
  CLI::Option* seed;
  CLI::Option* refine_iterations;
};

void Run(const ReconstructArgs& args, const Given& given) {
  PipelineConfig config;
  if (!args.preset.empty()) ApplyPipelinePreset(args.preset, &config);
  if (!args.config_file.empty()) ApplyPipelineConfigFile(args.config_file, &config);
  if (given.camera_model->count() > 0) config.initial_sfm.camera.camera_model = args.camera_model;
  if (given.camera_params->count() > 0) {
    const auto params = ParseDoubleList(args.camera_params);
    if (!params) {
      ThrowError("--camera-params '{}': expected comma-separated numbers", args.camera_params);
    }
    config.initial_sfm.camera.camera_params = *params;
  }
  if (args.single_camera) config.initial_sfm.camera.sharing = CameraSetupOptions::Sharing::kSingle;
  if (args.fix_intrinsics) config.fix_intrinsics = true;
  if (given.matcher->count() > 0) config.matching.matcher = args.matcher;
  if (given.pair_selection->count() > 0) config.matching.pair_selection = args.pair_selection;
  if (given.max_image_size->count() > 0) config.matching.max_image_size = args.max_image_size;
  if (given.threads->count() > 0) config.num_threads = args.threads;
  if (given.seed->count() > 0) config.seed = args.seed;
  if (args.skip_extension) config.skip_extension = true;
  if (given.refine_iterations->count() > 0)
    config.refinement.num_iterations = args.refine_iterations;
  try {
    config.Check();
  } catch (const Error& e) {
    // The checks name the option, not where its value came from.
    if (args.config_file.empty()) throw;
    ThrowError("{} (options from {} and the command line)", e.what(), args.config_file);
  }
  if (args.print_config) {
    fmt::print("{}\n", PipelineConfigToJson(config).dump(2));
    return;
  }
  if (args.images.empty() || args.output.empty()) {
    ThrowError("reconstruct needs --images and --output (or --print-config)");
  }
  ReconstructOptions options;
  options.image_dir = args.images;
  options.output_dir = args.output;
  options.known_poses = args.known_poses;
  options.match_store = args.match_store;
  options.config = config;
  options.resume = args.resume;
  options.stop_after = args.stop_after;
  if (!args.refine_shard.empty()) {
    options.refine_shard = ParseShard(args.refine_shard, "--refine-shard");
    if (!args.resume) ThrowError("--refine-shard continues a run: pass --resume as well");
  }
  options.overwrite = args.overwrite;
  options.version = kVersion;
  options.command_line = args.command_line;
  const ReconstructResult result = RunReconstruct(options);
  if (!result.stopped.empty()) {
    fmt::print("{}: {}\n", args.output, result.stopped);
    return;
  }
  fmt::print("{}wrote {}\n", result.Report(), args.output);
}

}  // namespace

void RegisterReconstructCommand(CLI::App& app) {
  auto args = std::make_shared<ReconstructArgs>();
  auto given = std::make_shared<Given>();
  CLI::App* cmd = app.add_subcommand(
      "reconstruct",
      "Photos to a refined dense model: matching, initial SfM, track extension, refinement");
  cmd->add_option("--images", args->images, "Image folder (searched recursively)");
  cmd->add_option("--output", args->output,
                  "Output folder: sparse/, sparse-txt/, points.ply, gaussians.ply, summary.json, "
                  "report.html, logs/, stages/");
  cmd->add_option("--known-poses", args->known_poses,
                  "COLMAP model with poses and intrinsics (triangulation task: poses stay fixed)");
  cmd->add_option("--matches", args->match_store,
                  "Match store filled beforehand by densesfm match (e.g. --shard tasks of a "
                  "cluster job); pairs it lacks are matched into it");
  given->camera_model =
      cmd->add_option("--camera-model", args->camera_model,
                      "COLMAP camera model for unknown intrinsics (SIMPLE_RADIAL)");
  given->camera_params =
      cmd->add_option("--camera-params", args->camera_params,
                      "Intrinsics, comma-separated in the model's order: the starting "
                      "value, refined unless --fix-intrinsics");
  cmd->add_flag("--single-camera", args->single_camera, "One camera for all images");
  cmd->add_flag("--fix-intrinsics", args->fix_intrinsics,
                "Keep --camera-params (or the --known-poses model's intrinsics) exactly as "
                "given in every bundle adjustment; without it they are refined");
  given->matcher = cmd->add_option("--matcher", args->matcher,
                                   "epipm (built-in) or torchscript:PATH (default epipm)");
  given->pair_selection =
      cmd->add_option("--pair-selection", args->pair_selection,
                      "auto (exhaustive up to 40 images, else retrieval), exhaustive, retrieval "
                      "or sequential:K (video: each image with the next K by name)");
  given->max_image_size = cmd->add_option("--max-image-size", args->max_image_size,
                                          "Longest side at matching resolution (default 840)");
  given->threads = cmd->add_option("--threads", args->threads, "Threads (default: all cores)");
  given->seed = cmd->add_option("--seed", args->seed, "Random seed (default 0)")
                    ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--skip-extension", args->skip_extension,
                "Leave out track extension (ablation; no gaussians.ply)");
  given->refine_iterations = cmd->add_option("--refine-iterations", args->refine_iterations,
                                             "Refinement iterations (default 2; 0: none)");
  cmd->add_option("--preset", args->preset,
                  fmt::format("Named option set under --config ({}; paper: the paper's schedule "
                              "and kernelized track refinement; fast: half the splatting, one "
                              "refinement iteration)",
                              fmt::join(PipelinePresetNames(), ", ")));
  cmd->add_option("--config", args->config_file, "JSON file overriding any stage option");
  cmd->add_flag("--print-config", args->print_config,
                "Print the options as JSON (defaults, --config and flags applied) and exit");
  cmd->add_flag("--resume", args->resume, "Continue an interrupted run in --output");
  cmd->add_option("--stop-after", args->stop_after,
                  "Stop once this stage is finished: matches, initial, extended, refined-N");
  cmd->add_option("--refine-shard", args->refine_shard,
                  "With --resume: match the I-th of N blocks of tracks of the next refinement "
                  "stage, then stop (a later run applies the N chunks; I/N, 0-based)");
  cmd->add_flag("--overwrite", args->overwrite,
                "Replace a previous densesfm output in --output (other files are kept)");
  cmd->callback([args, given, cmd] {
    // The options as given, for summary.json and the log.
    args->command_line = "densesfm reconstruct";
    for (const CLI::Option* opt : cmd->get_options()) {
      if (opt->count() == 0 || opt->get_name() == "--help") continue;
      args->command_line += " " + opt->get_name();
      if (opt->get_type_size() != 0) {
        for (const std::string& value : opt->results()) args->command_line += " " + value;
      }
    }
    Run(*args, *given);
  });
}

}  // namespace densesfm::cli
