#include "densesfm/pipeline/pipeline_config.h"

#include <gtest/gtest.h>

#include <algorithm>

#include "densesfm/testing/testing.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

using nlohmann::json;

std::string ErrorOf(const json& j) {
  PipelineConfig config;
  try {
    ApplyPipelineConfigJson(j, "cfg.json", &config);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(PipelineConfig, DefaultsRoundTrip) {
  const PipelineConfig defaults;
  const json j = PipelineConfigToJson(defaults);
  EXPECT_EQ(j.at("refinement").at("num_iterations"), 2);
  EXPECT_EQ(j.at("refinement").at("search_windows"), json::array({15, 11}));
  EXPECT_EQ(j.at("refinement").at("reference_windows"), json::array({7, 3}));
  EXPECT_EQ(j.at("gaussians").at("num_iterations"), 200);
  EXPECT_TRUE(j.at("refinement").at("ray_refinement").get<bool>());
  EXPECT_EQ(j.at("matching").at("max_image_size"), 840);
  EXPECT_EQ(j.at("initial_sfm").at("ba").at("loss"), "cauchy");
  EXPECT_EQ(j.at("extension").at("visibility").at("threshold"), 0.5);
  EXPECT_EQ(j.at("refinement").at("track_refinement").at("features").at("type"), "daisy");
  // Applying the printed defaults changes nothing.
  PipelineConfig copy;
  ApplyPipelineConfigJson(j, "defaults", &copy);
  EXPECT_EQ(PipelineConfigToJson(copy), j);
  EXPECT_NO_THROW(defaults.Check());
}

// The paper preset: supplementary §B.1's schedule and the kernelized matcher;
// everything else stays at the defaults.
TEST(PipelineConfig, PaperPresetSetsThePapersScheduleAndRefiner) {
  PipelineConfig config;
  ApplyPipelinePreset("paper", &config);
  EXPECT_EQ(config.gaussians.num_iterations, 6000);
  EXPECT_EQ(config.gaussians.position_lr_max_steps, 6000);
  EXPECT_EQ(config.gaussians.densify_from, 1500);
  EXPECT_EQ(config.gaussians.densify_until, 5000);
  EXPECT_EQ(config.gaussians.densify_interval, 500);
  EXPECT_EQ(config.gaussians.sh_degree_interval, 500);
  EXPECT_EQ(config.gaussians.opacity_reset_start, 2001);
  EXPECT_TRUE(config.refinement.refine_tracks);
  EXPECT_FALSE(config.refinement.ray_refinement);
  EXPECT_EQ(config.refinement.bundle_adjustment.loss_scale, 1.0);
  EXPECT_EQ(config.matching.max_image_size, PipelineConfig{}.matching.max_image_size);
  EXPECT_NO_THROW(config.Check());
  const std::vector<std::string> names = PipelinePresetNames();
  EXPECT_NE(std::find(names.begin(), names.end(), "paper"), names.end());
  try {
    ApplyPipelinePreset("papr", &config);
    ADD_FAILURE() << "unknown preset accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--preset 'papr': unknown (known: fast, paper)"),
              std::string::npos)
        << e.what();
  }
}

TEST(PipelineConfig, FastPresetHalvesTheSplattingAndRefinesOnce) {
  PipelineConfig config;
  ApplyPipelinePreset("fast", &config);
  EXPECT_EQ(config.gaussians.num_iterations, 100);
  EXPECT_EQ(config.gaussians.position_lr_max_steps, 100);
  EXPECT_LT(config.gaussians.densify_until, config.gaussians.num_iterations);
  EXPECT_EQ(config.refinement.num_iterations, 1);
  EXPECT_TRUE(config.refinement.ray_refinement);
  EXPECT_NO_THROW(config.Check());
}

TEST(PipelineConfig, OverridesNestedOptions) {
  PipelineConfig config;
  ApplyPipelineConfigJson(json::parse(R"({"seed": 7, "threads": 3, "skip_extension": true,
        "gaussians": {"num_iterations": 50, "resolution_scale": 1},
        "initial_sfm": {"camera": {"sharing": "single", "camera_params": [300, 160, 120]}},
        "refinement": {"bundle_adjustment": {"loss": "huber"}, "search_windows": [13]}})"),
                          "cfg", &config);
  EXPECT_EQ(config.seed, 7u);
  EXPECT_TRUE(config.skip_extension);
  EXPECT_EQ(config.gaussians.num_iterations, 50);
  EXPECT_EQ(config.gaussians.resolution_scale, 1.0);
  EXPECT_EQ(config.initial_sfm.camera.sharing, CameraSetupOptions::Sharing::kSingle);
  EXPECT_EQ(config.initial_sfm.camera.camera_params, (std::vector<double>{300, 160, 120}));
  EXPECT_EQ(config.refinement.bundle_adjustment.loss, BundleAdjustmentOptions::Loss::kHuber);
  EXPECT_EQ(config.refinement.search_windows, std::vector<int>{13});
  // Untouched options keep their defaults.
  EXPECT_EQ(config.gaussians.densify_from, GaussianTrainerOptions{}.densify_from);
  config.Propagate();
  EXPECT_EQ(config.matching.num_threads, 3);
  EXPECT_EQ(config.initial_sfm.mapping.num_threads, 3);
  EXPECT_EQ(config.refinement.refinement.num_threads, 3);
  EXPECT_EQ(config.gaussians.seed, 7u);
  EXPECT_EQ(config.initial_sfm.matching_max_image_size, config.matching.max_image_size);
}

// One key holds given intrinsics in every stage: the initial SfM (mapping
// and bundle adjustment) and the refinement and re-registration bundle
// adjustments, which otherwise refine the focal length.
TEST(PipelineConfig, FixIntrinsicsReachesEveryBundleAdjustment) {
  PipelineConfig config;
  EXPECT_FALSE(config.fix_intrinsics);
  ApplyPipelineConfigJson(json::parse(R"({"fix_intrinsics": true})"), "cfg", &config);
  config.initial_sfm.camera.camera_model = "PINHOLE";
  config.initial_sfm.camera.camera_params = {300, 300, 160, 120};
  config.initial_sfm.refine_intrinsics_known = true;
  EXPECT_NO_THROW(config.Check());
  config.Propagate();
  EXPECT_TRUE(config.initial_sfm.fix_intrinsics);
  EXPECT_FALSE(config.initial_sfm.refine_intrinsics_known);
  for (int i = 0; i < 2; ++i) {
    const BundleAdjustmentOptions ba = config.refinement.BundleAdjustmentForIteration(i);
    EXPECT_FALSE(ba.refine_focal_length);
    EXPECT_FALSE(ba.refine_principal_point);
    EXPECT_FALSE(ba.refine_extra_params);
    EXPECT_TRUE(ba.refine_poses);
  }
  EXPECT_EQ(PipelineConfigToJson(config).at("fix_intrinsics"), true);
  // Without given parameters (a known-pose run keeps the model's) the
  // initial SfM option stays off and the options remain valid.
  PipelineConfig known;
  known.fix_intrinsics = true;
  EXPECT_NO_THROW(known.Check());
  known.Propagate();
  EXPECT_FALSE(known.initial_sfm.fix_intrinsics);
  EXPECT_FALSE(known.refinement.bundle_adjustment.refine_focal_length);
  // The default refines them.
  PipelineConfig defaults;
  defaults.Propagate();
  EXPECT_TRUE(defaults.refinement.bundle_adjustment.refine_focal_length);
  EXPECT_TRUE(defaults.refinement.bundle_adjustment.refine_extra_params);
}

TEST(PipelineConfig, BadKeysAndValuesNameTheKey) {
  EXPECT_EQ(ErrorOf(json::parse(R"({"gaussians": {"num_iteration": 5}})")),
            "cfg.json: unknown option 'gaussians.num_iteration'");
  EXPECT_EQ(ErrorOf(json::parse(R"({"colour": 1})")), "cfg.json: unknown option 'colour'");
  EXPECT_EQ(ErrorOf(json::parse(R"({"seed": -1})")),
            "cfg.json: option 'seed' must be a non-negative integer");
  EXPECT_EQ(ErrorOf(json::parse(R"({"matching": {"max_image_size": "big"}})")),
            "cfg.json: option 'matching.max_image_size' must be an integer");
  EXPECT_EQ(ErrorOf(json::parse(R"({"matching": {"max_image_size": 1.5}})")),
            "cfg.json: option 'matching.max_image_size' must be an integer");
  EXPECT_EQ(ErrorOf(json::parse(R"({"skip_extension": 1})")),
            "cfg.json: option 'skip_extension' must be true or false");
  EXPECT_EQ(ErrorOf(json::parse(R"({"refinement": {"search_windows": [15, "x"]}})")),
            "cfg.json: option 'refinement.search_windows[1]' must be an integer");
  EXPECT_EQ(
      ErrorOf(json::parse(R"({"initial_sfm": {"ba": {"loss": "l2"}}})")),
      "cfg.json: option 'initial_sfm.ba.loss' must be one of trivial, cauchy, huber, soft_l1");
  EXPECT_EQ(ErrorOf(json::parse(R"({"gaussians": 3})")),
            "cfg.json: option 'gaussians' must be a JSON object");
  EXPECT_EQ(ErrorOf(json::parse("[1]")), "cfg.json: option '' must be a JSON object");
}

TEST(PipelineConfig, FileErrorsNameTheFile) {
  const auto dir = testing::MakeScratchDir();
  PipelineConfig config;
  WriteFileAtomically(dir / "bad.json", "{\"seed\": 1,\n  oops}\n");
  try {
    ApplyPipelineConfigFile(dir / "bad.json", &config);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.json: invalid JSON"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("line 2"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ApplyPipelineConfigFile(dir / "missing.json", &config), Error);
  // Regression (fuzz_pipeline_config): a number too large for a double made
  // nlohmann throw out_of_range, which escaped as an uncaught exception.
  WriteFileAtomically(dir / "overflow.json", "{\"gaussians\": {\"num_iterations\": 3e3233}}");
  try {
    ApplyPipelineConfigFile(dir / "overflow.json", &config);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("overflow.json: invalid JSON: number overflow"),
              std::string::npos)
        << e.what();
  }
  WriteFileAtomically(dir / "ok.json", R"({"gaussians": {"num_iterations": 10}})");
  ApplyPipelineConfigFile(dir / "ok.json", &config);
  EXPECT_EQ(config.gaussians.num_iterations, 10);
  // Invalid values are caught by Check, naming the stage.
  config.gaussians.resolution_scale = 2.0;
  EXPECT_THROW(config.Check(), Error);
  // A file is applied before the command line, so it is not checked alone:
  // fixed intrinsics are valid once --camera-params gives them (regression:
  // the compare script's GT-intrinsics config was refused).
  PipelineConfig fresh;
  WriteFileAtomically(dir / "fixed.json", R"({"initial_sfm": {"fix_intrinsics": true}})");
  ApplyPipelineConfigFile(dir / "fixed.json", &fresh);
  EXPECT_THROW(fresh.Check(), Error);
  fresh.initial_sfm.camera.camera_params = {500, 320, 240, 0};  // SIMPLE_RADIAL
  EXPECT_NO_THROW(fresh.Check());
  // A key given twice in one object is a mistake, not "the last one wins";
  // the same key in two objects is fine.
  WriteFileAtomically(dir / "twice.json",
                      R"({"seed": 1, "gaussians": {"num_iterations": 5, "num_iterations": 6}})");
  try {
    ApplyPipelineConfigFile(dir / "twice.json", &fresh);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("twice.json: key 'num_iterations' appears twice"),
              std::string::npos)
        << e.what();
  }
  WriteFileAtomically(
      dir / "nested.json",
      R"({"gaussians": {"max_image_size": 800}, "matching": {"max_image_size": 800}})");
  PipelineConfig other;
  EXPECT_NO_THROW(ApplyPipelineConfigFile(dir / "nested.json", &other));
}

}  // namespace
}  // namespace densesfm
