#include "densesfm/pipeline/initial_sfm.h"

#include <set>
#include <string>
#include <system_error>
#include <unistd.h>

#include <gtest/gtest.h>

#include "densesfm/eval/pose_auc.h"
#include "densesfm/mapping/colmap_process.h"
#include "densesfm/synth/synthetic_scene.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

namespace fs = std::filesystem;

// A rendered 6-view scene on disk and exact matches: every GT surface sample
// projected into each pair of images that see it (so tracks span many views).
struct Fixture {
  SyntheticScene scene;
  fs::path image_dir;
  std::vector<PairMatches> matches;
};

const Fixture& SharedFixture() {
  static const Fixture fixture = [] {
    SyntheticSceneOptions options;
    options.num_images = 6;
    options.width = 320;
    options.height = 240;
    options.supersampling = 1;
    options.num_gt_points = 4000;
    options.seed = 3;
    Fixture f{GenerateSyntheticScene(options), {}, {}};
    // Not MakeScratchDir(): that folder belongs to (and is wiped by) one test.
    const fs::path dir =
        fs::temp_directory_path() / ("densesfm-initial-sfm-fixture-" + std::to_string(::getpid()));
    fs::remove_all(dir);
    static const struct Cleanup {
      fs::path dir;
      ~Cleanup() {
        std::error_code ec;
        fs::remove_all(dir, ec);
      }
    } cleanup{dir};
    f.scene.Write(dir);
    f.image_dir = dir / "images";
    const Reconstruction& gt = f.scene.model();
    std::vector<image_t> ids;
    for (const auto& [id, image] : gt.Images()) ids.push_back(id);
    for (size_t i = 0; i < ids.size(); ++i) {
      for (size_t j = i + 1; j < ids.size(); ++j) {
        const Image& a = gt.GetImage(ids[i]);
        const Image& b = gt.GetImage(ids[j]);
        PairMatches pair{a.name, b.name, "", {}};
        for (const Eigen::Vector3d& x : f.scene.gt_points().points) {
          if (!f.scene.IsVisible(a.image_id, x) || !f.scene.IsVisible(b.image_id, x)) continue;
          Eigen::Vector2d xa, xb;
          if (!gt.CameraOf(a).ProjectPoint(a.cam_from_world * x, &xa)) continue;
          if (!gt.CameraOf(b).ProjectPoint(b.cam_from_world * x, &xb)) continue;
          pair.matches.push_back({static_cast<float>(xa.x()), static_cast<float>(xa.y()),
                                  static_cast<float>(xb.x()), static_cast<float>(xb.y()), 1.0f});
        }
        f.matches.push_back(std::move(pair));
      }
    }
    return f;
  }();
  return fixture;
}

void ExpectOneObservationPerImage(const Reconstruction& model) {
  for (const auto& [point_id, point] : model.Points3D()) {
    std::set<image_t> seen;
    for (const TrackElement& el : point.track) {
      EXPECT_TRUE(seen.insert(el.image_id).second)
          << "point " << point_id << " image " << el.image_id;
    }
  }
}

InitialSfmOptions TestOptions() {
  InitialSfmOptions options;
  options.num_threads = 2;
  return options;
}

TEST(InitialSfm, UnknownPosesRegisterAllImagesAccurately) {
  if (!testing::HaveColmap()) GTEST_SKIP() << "colmap not installed";
  const Fixture& f = SharedFixture();
  const fs::path work = testing::MakeScratchDir() / "work";
  const InitialSfmResult result =
      RunInitialSfm(TestOptions(), f.image_dir, f.matches, std::nullopt, work);
  const InitialSfmSummary& s = result.summary;
  EXPECT_FALSE(s.known_poses);
  EXPECT_EQ(s.num_registered_images, 6u);
  EXPECT_TRUE(s.unregistered_images.empty());
  EXPECT_EQ(result.coarse_model.Images().size(), 6u);
  EXPECT_GT(s.num_points, 1000u);
  EXPECT_GT(s.mean_track_length, 2.5);  // Exact multi-view matches give long tracks.
  EXPECT_LT(s.mean_reprojection_error, 1.0);
  EXPECT_TRUE(fs::exists(work / "colmap.log"));
  result.model.Validate("initial sfm model");
  ExpectOneObservationPerImage(result.model);

  const PoseEvaluation coarse = EvaluatePoses(f.scene.model(), result.coarse_model);
  const PoseEvaluation refined = EvaluatePoses(f.scene.model(), result.model);
  ASSERT_EQ(refined.pairs.size(), 15u);
  double max_rotation = 0.0;
  for (const PairPoseError& pair : refined.pairs) {
    ASSERT_TRUE(pair.registered);
    EXPECT_LT(pair.rotation_error_deg, 0.5);
    max_rotation = std::max(max_rotation, pair.rotation_error_deg);
  }
  // Raw matches + BA must not be worse than COLMAP on quantized ones.
  EXPECT_LE(refined.median_error_deg, coarse.median_error_deg + 1e-3);
  // Unknown SIMPLE_RADIAL intrinsics recover the true focal length (300 px).
  for (const auto& [id, camera] : result.model.Cameras()) {
    EXPECT_NEAR(camera.MeanFocalLength(), 300.0, 3.0);
  }
  RecordProperty("max_rotation_error_deg", std::to_string(max_rotation));
}

TEST(InitialSfm, KnownPosesStayBitIdenticalAndPointsAreExact) {
  const Fixture& f = SharedFixture();
  const Reconstruction& gt = f.scene.model();
  const fs::path work = testing::MakeScratchDir();
  const InitialSfmResult result = RunInitialSfm(TestOptions(), f.image_dir, f.matches, gt, work);
  const InitialSfmSummary& s = result.summary;
  EXPECT_TRUE(s.known_poses);
  EXPECT_EQ(s.num_registered_images, 6u);
  EXPECT_DOUBLE_EQ(s.timings.mapping_seconds, 0.0);
  EXPECT_GT(s.num_points, 1000u);
  // Matches are float32: sub-millipixel residuals only.
  EXPECT_LT(s.mean_reprojection_error, 1e-2);
  ExpectOneObservationPerImage(result.model);
  for (const auto& [id, image] : gt.Images()) {
    const Image& out = result.model.GetImage(id);
    EXPECT_EQ(out.cam_from_world.rotation.coeffs(), image.cam_from_world.rotation.coeffs());
    EXPECT_EQ(out.cam_from_world.translation, image.cam_from_world.translation);
  }
  for (const auto& [id, camera] : gt.Cameras()) {
    EXPECT_EQ(result.model.GetCamera(id).params, camera.params);
  }
  // Every point lies on the scene surface: its ray from the first view hits it.
  size_t checked = 0;
  for (const auto& [point_id, point] : result.model.Points3D()) {
    const TrackElement& el = point.track.front();
    const Eigen::Vector2d& xy = result.model.GetImage(el.image_id).points2D[el.point2D_idx].xy;
    const auto hit = f.scene.CastRay(el.image_id, xy);
    ASSERT_TRUE(hit.has_value());
    EXPECT_LT((*hit - point.xyz).norm(), 1e-3) << point_id;
    if (++checked == 200) break;
  }
  // Colours come from the images, not the default black.
  size_t coloured = 0;
  for (const auto& [point_id, point] : result.model.Points3D()) coloured += point.color.any();
  EXPECT_GT(coloured, s.num_points / 2);
}

TEST(InitialSfm, BundleAdjustmentRoundsRepeatWhileTheFilterRemovesObservations) {
  const Fixture& f = SharedFixture();
  // Every 10th match of each pair moved 3.5 px in B: within the triangulation
  // gate (4 px), over the filter's 3 px once the BA has fitted the rest.
  std::vector<PairMatches> noisy = f.matches;
  for (PairMatches& pair : noisy) {
    for (size_t k = 0; k < pair.matches.size(); k += 10) pair.matches[k].xb += 3.5f;
  }
  InitialSfmOptions options = TestOptions();
  options.ba_rounds = 1;
  const InitialSfmSummary one =
      RunInitialSfm(options, f.image_dir, noisy, f.scene.model(), testing::MakeScratchDir())
          .summary;
  EXPECT_EQ(one.ba_rounds, 1);
  ASSERT_GT(one.ba.filter.num_observations_removed, 0u);
  options.ba_rounds = 3;
  const InitialSfmSummary more =
      RunInitialSfm(options, f.image_dir, noisy, f.scene.model(), testing::MakeScratchDir())
          .summary;
  // Round 2 removes nothing more on this scene, so round 3 is not run.
  EXPECT_EQ(more.ba_rounds, 2);
  // Removals sum over the rounds.
  EXPECT_GE(more.ba.filter.num_observations_removed, one.ba.filter.num_observations_removed);
  EXPECT_LE(more.mean_reprojection_error, one.mean_reprojection_error + 1e-9);
  options.ba_rounds = 0;
  EXPECT_THROW(options.Check(), Error);
}

TEST(InitialSfm, KnownPosesReportImagesMissingFromTheModel) {
  const Fixture& f = SharedFixture();
  Reconstruction partial = f.scene.model();
  const image_t dropped = partial.Images().begin()->first;
  const std::string dropped_name = partial.GetImage(dropped).name;
  partial.DeleteImage(dropped);
  const InitialSfmResult result =
      RunInitialSfm(TestOptions(), f.image_dir, f.matches, partial, testing::MakeScratchDir());
  EXPECT_EQ(result.summary.num_registered_images, 5u);
  EXPECT_EQ(result.summary.unregistered_images, std::vector<std::string>{dropped_name});
  EXPECT_FALSE(result.model.Images().contains(dropped));
}

TEST(InitialSfm, BadInputThrowsClearErrors) {
  const Fixture& f = SharedFixture();
  const fs::path work = testing::MakeScratchDir();
  // No matches at all.
  EXPECT_THROW(RunInitialSfm(TestOptions(), f.image_dir, {}, f.scene.model(), work), Error);
  // Known-pose model with other names.
  Reconstruction renamed = f.scene.model();
  for (const auto& [id, image] : f.scene.model().Images()) {
    renamed.GetImage(id).name = "other_" + image.name;
  }
  try {
    RunInitialSfm(TestOptions(), f.image_dir, f.matches, renamed, work);
    ADD_FAILURE() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("names must match"), std::string::npos) << e.what();
  }
  // Matches naming an image that is not in the folder.
  std::vector<PairMatches> foreign = f.matches;
  foreign.front().name_a = "missing.png";
  try {
    RunInitialSfm(TestOptions(), f.image_dir, foreign, f.scene.model(), work);
    ADD_FAILURE() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("missing.png"), std::string::npos) << e.what();
  }
  // Fixed intrinsics need given intrinsics.
  InitialSfmOptions options = TestOptions();
  options.fix_intrinsics = true;
  EXPECT_THROW(options.Check(), Error);
}

}  // namespace
}  // namespace densesfm
