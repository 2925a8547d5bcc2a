// `densesfm synth`: renders a procedural scene with exact ground truth and
// writes it in the layout the other stages read (see SyntheticScene::Write).

#include <chrono>
#include <memory>
#include <string>

#include <spdlog/spdlog.h>

#include "densesfm/cli/commands.h"
#include "densesfm/synth/synthetic_scene.h"

namespace densesfm::cli {

void RegisterSynthCommand(CLI::App& app) {
  CLI::App* command = app.add_subcommand(
      "synth", "Render a synthetic scene (images, depth maps, GT model and points)");
  // Shared state: CLI11 stores pointers that must outlive this function.
  struct Args {
    SyntheticSceneOptions options;
    std::string output;
    std::string path = "orbit";
    bool no_occluder = false;
  };
  auto args = std::make_shared<Args>();
  SyntheticSceneOptions& o = args->options;
  command->add_option("--output", args->output, "Output directory")->required();
  command->add_option("--num-images", o.num_images, "Number of views")->capture_default_str();
  command->add_option("--width", o.width, "Image width in pixels")->capture_default_str();
  command->add_option("--height", o.height, "Image height in pixels")->capture_default_str();
  command->add_option("--focal-length", o.focal_length, "Focal length in pixels")
      ->capture_default_str();
  command->add_option("--path", args->path, "Camera path: orbit or forward")
      ->check(CLI::IsMember({"orbit", "forward"}))
      ->capture_default_str();
  command->add_option("--orbit-arc", o.orbit_arc_degrees, "Orbit arc in degrees")
      ->capture_default_str();
  command->add_option("--texture-contrast", o.texture_contrast, "Texture contrast in [0, 1]")
      ->capture_default_str();
  command->add_flag("--no-occluder", args->no_occluder, "Leave out the occluding pole");
  command->add_option("--noise", o.noise_sigma, "Gaussian image noise sigma (grey levels)")
      ->capture_default_str();
  command->add_option("--supersampling", o.supersampling, "Rays per pixel along each axis")
      ->capture_default_str();
  command->add_option("--num-gt-points", o.num_gt_points, "GT surface samples")
      ->capture_default_str();
  command->add_option("--seed", o.seed, "Random seed")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();

  command->callback([args] {
    SyntheticSceneOptions options = args->options;
    options.camera_path = args->path == "forward" ? SyntheticSceneOptions::CameraPath::kForward
                                                  : SyntheticSceneOptions::CameraPath::kOrbit;
    options.add_occluder = !args->no_occluder;
    options.Check();
    const auto start = std::chrono::steady_clock::now();
    const SyntheticScene scene = GenerateSyntheticScene(options);
    scene.Write(args->output);
    spdlog::info("synth: wrote {} views of {}x{} and {} GT points to {} in {:.2f} s",
                 scene.views().size(), options.width, options.height,
                 scene.gt_points().points.size(), args->output,
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  });
}

}  // namespace densesfm::cli
