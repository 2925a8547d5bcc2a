// `densesfm model-convert`: a COLMAP model (text or binary, auto-detected) to
// a text model, a binary model, or a PLY of its 3D points.

#include <filesystem>
#include <memory>
#include <string>

#include <fmt/format.h>

#include "densesfm/cli/commands.h"
#include "densesfm/io/colmap_model.h"
#include "densesfm/io/ply.h"
#include "densesfm/util/atomic_file.h"

namespace densesfm::cli {
namespace {

struct ModelConvertArgs {
  std::string input;
  std::string output;
  std::string output_type;
  bool ply_ascii = false;
};

void RunModelConvert(const ModelConvertArgs& args) {
  const Reconstruction model = ReadColmapModel(args.input);
  if (args.output_type == "ply") {
    const std::filesystem::path path(args.output);
    if (path.has_parent_path()) CreateDirectories(path.parent_path());
    WritePly(path, PointCloudFromReconstruction(model),
             args.ply_ascii ? PlyFormat::kAscii : PlyFormat::kBinaryLittleEndian);
  } else {
    WriteColmapModel(model, args.output,
                     args.output_type == "bin" ? ModelFormat::kBinary : ModelFormat::kText);
  }
  fmt::print("Wrote {} cameras, {} images, {} points to {} ({})\n", model.Cameras().size(),
             model.Images().size(), model.Points3D().size(), args.output, args.output_type);
}

}  // namespace

void RegisterModelConvertCommand(CLI::App& app) {
  auto args = std::make_shared<ModelConvertArgs>();
  CLI::App* cmd = app.add_subcommand(
      "model-convert", "Convert a COLMAP model (text or binary) to text, binary or PLY points");
  cmd->add_option("--input", args->input, "Model directory (.bin files preferred over .txt)")
      ->required();
  cmd->add_option("--output", args->output, "Output model directory, or .ply file for ply")
      ->required();
  cmd->add_option("--output-type", args->output_type, "txt, bin or ply")
      ->required()
      ->check(CLI::IsMember({"txt", "bin", "ply"}));
  cmd->add_flag("--ply-ascii", args->ply_ascii, "Write the PLY as ASCII instead of binary");
  cmd->callback([args] { RunModelConvert(*args); });
}

}  // namespace densesfm::cli
