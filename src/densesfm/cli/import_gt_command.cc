// `densesfm import-gt`: converts a data set's ground-truth cameras into a
// COLMAP model (cameras + posed images, no points) for evaluation.

#include <filesystem>
#include <string>

#include <spdlog/spdlog.h>

#include "densesfm/cli/commands.h"
#include "densesfm/gt/gt_import.h"
#include "densesfm/io/colmap_model.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/string_util.h"

namespace densesfm::cli {
namespace {

struct ImportGtArgs {
  std::string format;
  std::string input;
  std::string output;
  std::string output_type = "txt";
  std::string image_size;
  bool no_scale_mat = false;
  double share_tolerance = GtImportOptions().camera_share_tolerance_px;
};

void RunImportGt(const ImportGtArgs& args) {
  const GtFormat format = GtFormatFromName(args.format);
  const std::string type = ToLower(args.output_type);
  if (type != "txt" && type != "bin") {
    ThrowError("--output-type: expected 'txt' or 'bin', got '{}'", args.output_type);
  }
  GtImportOptions options;
  options.dtu_use_scale_mat = !args.no_scale_mat;
  options.camera_share_tolerance_px = args.share_tolerance;
  if (!args.image_size.empty()) {
    const auto parts = Split(args.image_size, 'x');
    const auto w = parts.size() == 2 ? ParseUnsigned(parts[0]) : std::nullopt;
    const auto h = parts.size() == 2 ? ParseUnsigned(parts[1]) : std::nullopt;
    if (!w || !h || *w == 0 || *h == 0) {
      ThrowError("--image-size: expected WIDTHxHEIGHT, got '{}'", args.image_size);
    }
    options.image_width = *w;
    options.image_height = *h;
  }
  options.Check();
  const Reconstruction reconstruction = ImportGroundTruth(format, args.input, options);
  WriteFolderAtomically(args.output, [&](const std::filesystem::path& temp) {
    WriteColmapModel(reconstruction, temp,
                     type == "bin" ? ModelFormat::kBinary : ModelFormat::kText);
  });
  spdlog::info("import-gt: {} images, {} cameras from {} ({}) -> {}",
               reconstruction.Images().size(), reconstruction.Cameras().size(), args.input,
               GtFormatName(format), args.output);
}

}  // namespace

void RegisterImportGtCommand(CLI::App& app) {
  auto args = std::make_shared<ImportGtArgs>();
  CLI::App* cmd = app.add_subcommand(
      "import-gt", "Convert ground-truth cameras of a data set into a COLMAP model");
  cmd->add_option("--format", args->format, "strecha, middlebury, projmatrix, dtu or nerf")
      ->required();
  cmd->add_option("--input", args->input, "data set folder (or its GT file)")->required();
  cmd->add_option("--output", args->output, "output model folder")->required();
  cmd->add_option("--output-type", args->output_type, "txt or bin")->capture_default_str();
  cmd->add_option("--image-size", args->image_size,
                  "WIDTHxHEIGHT when neither the GT file nor image files give it");
  cmd->add_flag("--no-scale-mat", args->no_scale_mat,
                "dtu: ignore scale_mat_i (keep world_mat's frame)");
  cmd->add_option("--camera-share-tolerance", args->share_tolerance,
                  "max intrinsics deviation (px) for all images to share one camera")
      ->capture_default_str();
  cmd->callback([args] { RunImportGt(*args); });
}

}  // namespace densesfm::cli
