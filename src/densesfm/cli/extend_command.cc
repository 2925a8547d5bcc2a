// `densesfm extend`: track extension via Gaussian Splatting (paper §3.2).
// Trains the Gaussians with the SfM points fixed, decides per view which SfM
// Gaussians are visible, adds the verified observations and writes the
// extended COLMAP binary model (plus extend.json, and optionally the 3DGS .ply).

#include <chrono>
#include <filesystem>
#include <memory>
#include <string>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <omp.h>
#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "densesfm/cli/commands.h"
#include "densesfm/io/colmap_model.h"
#include "densesfm/splatting/track_extension.h"
#include "densesfm/splatting/trainer.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/progress.h"
#include "densesfm/util/threads.h"

namespace densesfm::cli {
namespace {

namespace fs = std::filesystem;

struct ExtendArgs {
  std::string images;
  std::string model;
  std::string output;
  std::string gaussians_ply;
  int threads = -1;
  GaussianTrainerOptions trainer;
  TrackExtensionOptions extension;
};

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::string Histogram(const std::map<size_t, size_t>& h) {
  std::string out;
  for (const auto& [length, count] : h) out += fmt::format(" {}:{}", length, count);
  return out.empty() ? " (none)" : out;
}

nlohmann::json HistogramJson(const std::map<size_t, size_t>& h) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [length, count] : h) j[std::to_string(length)] = count;
  return j;
}

void RunExtend(ExtendArgs& args) {
  args.trainer.position_lr_max_steps = std::max(1, args.trainer.num_iterations);
  args.trainer.Check();
  args.extension.Check();
  if (args.threads != -1 && args.threads < 1) {
    ThrowError("--threads {}: must be >= 1 (-1: all cores)", args.threads);
  }
  omp_set_num_threads(ResolveThreadCount(args.threads));
  if (!fs::is_directory(args.images)) ThrowError("{}: image directory does not exist", args.images);
  CheckColmapModelDir(args.model);
  const auto t_start = std::chrono::steady_clock::now();
  Reconstruction model = ReadColmapModel(args.model);
  if (model.Points3D().empty()) ThrowError("{}: the model has no 3D points", args.model);
  std::vector<TrainingImage> images;
  for (const auto& [id, image] : model.Images()) {
    const fs::path path = fs::path(args.images) / image.name;
    cv::Mat mat = cv::imread(path.string(), cv::IMREAD_COLOR);
    if (mat.empty()) ThrowError("{}: missing or unreadable image", path.string());
    const Camera& camera = model.CameraOf(image);
    if (mat.cols != static_cast<int>(camera.width) || mat.rows != static_cast<int>(camera.height)) {
      ThrowError("{}: image is {}x{} but its camera is {}x{}", path.string(), mat.cols, mat.rows,
                 camera.width, camera.height);
    }
    images.push_back({id, std::move(mat)});
  }
  const double load_s = SecondsSince(t_start);

  auto t0 = std::chrono::steady_clock::now();
  GaussianTrainer trainer(model, images, args.trainer);
  images.clear();  // The trainer keeps its own float copies.
  {
    ProgressBar bar("extend: training", static_cast<size_t>(args.trainer.num_iterations));
    trainer.Train([&](int iteration, double loss, size_t count) {
      bar.SetStatus(fmt::format("it {} loss {:.4f}, {} Gaussians", iteration, loss, count));
      bar.Tick();
    });
  }
  const double train_s = SecondsSince(t0);

  t0 = std::chrono::steady_clock::now();
  const TrackExtensionReport report =
      ExtendTracks(trainer.gaussians(), trainer.sfm_info(), args.extension, &model);
  const double extend_s = SecondsSince(t0);
  model.Validate(args.output);

  t0 = std::chrono::steady_clock::now();
  const TrainingTimings& tt = trainer.timings();
  const double n = std::max(1, tt.iterations);
  const nlohmann::json summary = {
      {"num_points", report.num_points},
      {"num_gaussians", trainer.gaussians().size()},
      {"visible_candidates", report.visible_candidates},
      {"rejected_projection", report.rejected_projection},
      {"rejected_geometry", report.rejected_geometry},
      {"observations_added", report.observations_added},
      {"tracks_extended", report.tracks_extended},
      {"mean_track_length_before", report.mean_track_length_before},
      {"mean_track_length_after", report.mean_track_length_after},
      {"histogram_before", HistogramJson(report.histogram_before)},
      {"histogram_after", HistogramJson(report.histogram_after)},
      {"iterations", tt.iterations},
      {"ms_per_iteration",
       {{"forward", tt.forward / n},
        {"loss", tt.loss / n},
        {"backward", tt.backward / n},
        {"adam", tt.adam / n},
        {"densify", tt.densify / n}}},
      {"visibility_ms_per_view", report.visibility_ms_per_view},
      {"seconds", {{"load", load_s}, {"train", train_s}, {"extend", extend_s}}}};
  // Written into a temporary folder that replaces the output when complete.
  const fs::path output = fs::absolute(args.output).lexically_normal();
  WriteFolderAtomically(output, [&](const fs::path& temp) {
    WriteColmapModel(model, temp, ModelFormat::kBinary);
    WriteFileAtomically(temp / "extend.json", summary.dump(2) + "\n");
  });
  if (!args.gaussians_ply.empty()) WriteGaussiansPly(args.gaussians_ply, trainer.gaussians());
  const double write_s = SecondsSince(t0);

  fmt::print(
      "track extension: {} points, {} Gaussians after {} iterations\n"
      "  visible outside the track: {} (rejected: {} projection, {} geometry)\n"
      "  observations added: {}, tracks extended: {}\n"
      "  mean track length: {:.3f} -> {:.3f}\n"
      "  histogram before:{}\n"
      "  histogram after: {}\n"
      "  ms per iteration: forward {:.1f}, loss {:.1f}, backward {:.1f}, adam {:.1f}; "
      "visibility {:.1f} ms per view\n"
      "  seconds: load {:.1f}, train {:.1f}, extend {:.1f}, write {:.1f}\n"
      "wrote {}\n",
      report.num_points, trainer.gaussians().size(), tt.iterations, report.visible_candidates,
      report.rejected_projection, report.rejected_geometry, report.observations_added,
      report.tracks_extended, report.mean_track_length_before, report.mean_track_length_after,
      Histogram(report.histogram_before), Histogram(report.histogram_after), tt.forward / n,
      tt.loss / n, tt.backward / n, tt.adam / n, report.visibility_ms_per_view, load_s, train_s,
      extend_s, write_s, output.string());
}

}  // namespace

void RegisterExtendCommand(CLI::App& app) {
  auto args = std::make_shared<ExtendArgs>();
  CLI::App* cmd = app.add_subcommand(
      "extend", "Track extension via Gaussian Splatting visibility (Dense-SfM §3.2)");
  cmd->add_option("--images", args->images, "Image directory (names as in the model)")->required();
  cmd->add_option("--model", args->model, "Input COLMAP model directory (text or binary)")
      ->required();
  cmd->add_option("--output", args->output, "Output COLMAP binary model directory")->required();
  GaussianTrainerOptions& o = args->trainer;
  cmd->add_option("--iterations", o.num_iterations, "Training iterations")->capture_default_str();
  cmd->add_option("--train-max-size", o.max_image_size,
                  "Cap on the longest training side in pixels (0: none)")
      ->capture_default_str();
  cmd->add_option("--train-scale", o.resolution_scale, "Training resolution factor in (0, 1]")
      ->capture_default_str();
  cmd->add_option("--gaussians-ply", args->gaussians_ply, "Also write the trained 3DGS .ply");
  cmd->add_option("--max-gaussians", o.max_gaussians, "Cap on the number of Gaussians")
      ->capture_default_str();
  cmd->add_option("--threads", args->threads, "OpenMP threads (-1: all cores)")
      ->capture_default_str();
  cmd->add_option("--seed", o.seed, "Random seed (view order, splits)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--max-sampson-error", args->extension.max_sampson_error_px,
                  "Geometric check against the original observations (px)")
      ->capture_default_str();
  cmd->callback([args] { RunExtend(*args); });
}

}  // namespace densesfm::cli
