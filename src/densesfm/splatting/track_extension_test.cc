#include "densesfm/splatting/track_extension.h"

#include <chrono>
#include <cmath>
#include <fstream>
#include <tuple>

#include <omp.h>

#include <gtest/gtest.h>

#include "densesfm/splatting/raster_kernels.h"
#include "densesfm/splatting/trainer.h"
#include "densesfm/synth/synthetic_scene.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

// SfM model of a synthetic scene: GT surface points, each observed (exactly,
// by projection) in the first two views where it is truly visible.
struct TestScene {
  SyntheticScene scene;
  Reconstruction model;
  std::vector<TrainingImage> images;
};

TestScene MakeScene(int num_points) {
  SyntheticSceneOptions so;
  so.num_images = 5;
  so.width = 128;
  so.height = 96;
  so.focal_length = 110.0;
  so.num_gt_points = num_points;
  so.supersampling = 1;
  TestScene t{GenerateSyntheticScene(so), {}, {}};
  t.model = t.scene.model();
  const PointCloud& gt = t.scene.gt_points();
  for (size_t i = 0; i < gt.points.size(); ++i) {
    std::vector<TrackElement> track;
    for (const auto& [image_id, image] : t.model.Images()) {
      if (track.size() == 2) break;
      if (!t.scene.IsVisible(image_id, gt.points[i])) continue;
      Eigen::Vector2d xy;
      t.model.CameraOf(image).ProjectPoint(image.cam_from_world * gt.points[i], &xy);
      Image& mutable_image = t.model.GetImage(image_id);
      Point2D p2;
      p2.xy = xy;
      mutable_image.points2D.push_back(p2);
      track.push_back({image_id, static_cast<point2D_t>(mutable_image.points2D.size() - 1)});
    }
    if (track.size() == 2) {
      t.model.AddPoint3D(gt.points[i], track,
                         gt.colors.empty() ? Vector3ub(128, 128, 128) : gt.colors[i]);
    }
  }
  for (const SyntheticView& v : t.scene.views()) t.images.push_back({v.image_id, v.image});
  return t;
}

TEST(SfmGaussians, ScaleIsMaxTrackDepthOverFocal) {
  const TestScene t = MakeScene(300);
  SfmGaussianInfo info;
  const Gaussians g = SfmGaussiansFromReconstruction(t.model, 1, &info);
  ASSERT_EQ(g.num_fixed, t.model.Points3D().size());
  ASSERT_GT(g.num_fixed, 50u);
  for (size_t i = 0; i < g.num_fixed; ++i) {
    const Point3D& p = t.model.GetPoint3D(info.point_ids[i]);
    double d_max = 0;
    for (const TrackElement& el : p.track) {
      d_max = std::max(d_max, (t.model.GetImage(el.image_id).cam_from_world * p.xyz).z());
    }
    EXPECT_NEAR(std::exp(g.log_scale[3 * i]), d_max / 110.0, 1e-6 * d_max);
    EXPECT_EQ(g.log_scale[3 * i], g.log_scale[3 * i + 2]);
    EXPECT_EQ(g.quat[4 * i], 1.0f);
    EXPECT_NEAR(g.sh[g.sh_stride() * i] * kShC0 + 0.5, p.color[0] / 255.0, 1e-6);
    EXPECT_EQ(g.sh[g.sh_stride() * i + 3], 0.0f);
  }
}

TEST(GaussianTrainer, LossDecreasesAndFixedBlockIsUntouched) {
  const TestScene t = MakeScene(800);
  GaussianTrainerOptions o;
  o.num_iterations = 60;
  o.resolution_scale = 0.5;
  o.densify_from = 20;
  o.densify_interval = 20;
  o.densify_until = 60;
  o.densify_grad_threshold = 2e-4;
  o.position_lr_max_steps = 60;
  o.sh_degree_interval = 30;
  o.opacity_reset_start = 1000;  // No reset: it would dominate the last losses.
  o.prune_from = 20;
  GaussianTrainer trainer(t.model, t.images, o);
  const Gaussians initial = trainer.gaussians();
  std::vector<double> losses;
  std::vector<size_t> counts;
  trainer.Train([&](int, double loss, size_t count) {
    losses.push_back(loss);
    counts.push_back(count);
  });
  ASSERT_EQ(losses.size(), 60u);
  double first = 0, last = 0;
  for (int i = 0; i < 10; ++i) first += losses[i], last += losses[50 + i];
  EXPECT_LT(last, 0.9 * first);  // Sums of 10 losses.
  const Gaussians& g = trainer.gaussians();
  ASSERT_EQ(g.num_fixed, initial.num_fixed);
  for (size_t i = 0; i < 3 * g.num_fixed; ++i) {
    ASSERT_EQ(g.mean[i], initial.mean[i]);
    ASSERT_EQ(g.log_scale[i], initial.log_scale[i]);
  }
  for (size_t i = 0; i < g.num_fixed; ++i) ASSERT_EQ(g.opacity_logit[i], initial.opacity_logit[i]);
  EXPECT_NE(counts.back(), counts.front()) << "densification/pruning changed nothing";
  const auto& ti = trainer.timings();
  EXPECT_EQ(ti.iterations, 60);
  // The model exports as a standard 3DGS PLY.
  const auto dir = testing::MakeScratchDir();
  WriteGaussiansPly(dir / "model.ply", g);
  std::ifstream in(dir / "model.ply", std::ios::binary);
  std::string line, header;
  while (std::getline(in, line) && line != "end_header") header += line + "\n";
  EXPECT_NE(header.find(fmt::format("element vertex {}", g.size())), std::string::npos);
  EXPECT_NE(header.find("property float f_rest_8"), std::string::npos);
  EXPECT_NE(header.find("property float rot_3"), std::string::npos);
  const auto body_start = in.tellg();
  in.seekg(0, std::ios::end);
  EXPECT_EQ(static_cast<size_t>(in.tellg() - body_start), g.size() * 26 * sizeof(float));
}

// Dense SfM models can have more points than the Gaussian budget: the
// trainable set then starts from an even subset (at least a quarter of the
// points), and the training images respect the longest-side cap.
TEST(GaussianTrainer, InitialSetAndTrainingSizeRespectTheBudget) {
  const TestScene t = MakeScene(800);
  const size_t n = t.model.Points3D().size();
  GaussianTrainerOptions o;
  o.num_iterations = 2;
  {
    GaussianTrainer trainer(t.model, t.images, o);  // Default cap: one per point.
    EXPECT_EQ(trainer.gaussians().num_fixed, n);
    EXPECT_EQ(trainer.gaussians().num_trainable(), n);
  }
  o.max_gaussians = n + n / 2;
  {
    GaussianTrainer trainer(t.model, t.images, o);
    EXPECT_EQ(trainer.gaussians().num_trainable(), n / 2);
  }
  o.max_gaussians = n / 2;  // Below the fixed set: a quarter of the points.
  {
    GaussianTrainer trainer(t.model, t.images, o);
    EXPECT_EQ(trainer.gaussians().num_trainable(), n / 4);
  }
  // The training side cap only changes speed, not what trains: a step runs.
  o = GaussianTrainerOptions{};
  o.max_image_size = 40;
  GaussianTrainer trainer(t.model, t.images, o);
  EXPECT_TRUE(std::isfinite(trainer.Step(1)));
  o.max_image_size = -1;
  EXPECT_THROW(o.Check(), Error);
}

TEST(GaussianTrainer, OptionsAreChecked) {
  GaussianTrainerOptions o;
  o.densify_interval = 0;
  EXPECT_THROW(o.Check(), Error);
  o = GaussianTrainerOptions{};
  o.max_sh_degree = 3;
  EXPECT_THROW(o.Check(), Error);
  VisibilityOptions v;
  v.stop_transmittance = 0.9;  // Would change the 0.5 decision.
  EXPECT_THROW(v.Check(), Error);
}

struct VisibilityScore {
  size_t tp = 0, fp = 0, fn = 0;
  double precision() const { return tp / std::max<double>(1, tp + fp); }
  double recall() const { return tp / std::max<double>(1, tp + fn); }
};

// Precision/recall of the visibility decision on (point, image) pairs outside
// the original track that project into the image, against ray-cast GT.
VisibilityScore ScoreVisibility(const TestScene& t, const SfmGaussianInfo& info,
                                const std::vector<std::vector<float>>& vis) {
  VisibilityScore score;
  std::vector<image_t> image_ids;
  for (const auto& [id, image] : t.model.Images()) image_ids.push_back(id);
  for (size_t v = 0; v < image_ids.size(); ++v) {
    const Image& image = t.model.GetImage(image_ids[v]);
    const Camera& camera = t.model.CameraOf(image);
    for (size_t g = 0; g < info.point_ids.size(); ++g) {
      const Point3D& p0 = t.model.GetPoint3D(info.point_ids[g]);
      bool in_track = false;
      for (const auto& el : p0.track) in_track = in_track || el.image_id == image_ids[v];
      Eigen::Vector2d xy;
      if (in_track || !camera.ProjectPoint(image.cam_from_world * p0.xyz, &xy) || xy.x() < 0 ||
          xy.y() < 0 || xy.x() >= camera.width || xy.y() >= camera.height) {
        continue;
      }
      const bool predicted = vis[v][g] > 0.5f;
      const bool truth = t.scene.IsVisible(image_ids[v], p0.xyz, 1e-2);
      score.tp += predicted && truth;
      score.fp += predicted && !truth;
      score.fn += !predicted && truth;
    }
  }
  return score;
}

std::vector<std::vector<float>> AllViewsVisibility(const TestScene& t, const Gaussians& g,
                                                   const VisibilityOptions& options) {
  std::vector<std::vector<float>> vis;
  for (const auto& [id, image] : t.model.Images()) {
    vis.push_back(ComputeSfmVisibility(
        g, RenderCamera<float>::FromImage(t.model.CameraOf(image), image, 1.0), options));
  }
  return vis;
}

GaussianTrainerOptions ShortTraining(int iterations) {
  GaussianTrainerOptions o;
  o.num_iterations = iterations;
  o.resolution_scale = 0.5;
  o.densify_from = iterations / 2;
  o.densify_interval = iterations / 4;
  o.densify_until = iterations;
  o.position_lr_max_steps = iterations;
  o.sh_degree_interval = iterations / 2;
  return o;
}

TEST(TrackExtension, AddsTrulyVisibleObservations) {
  TestScene t = MakeScene(1500);
  GaussianTrainer trainer(t.model, t.images, ShortTraining(60));
  trainer.Train();
  const TestScene original = t;
  // The literal Eq. 3 pass (plain compositing order, SfM Gaussians as built)
  // against the default one (3 % occluder depth margin, sigma >= 0.5 px).
  VisibilityOptions literal;
  literal.occluder_depth_margin = 0.0;
  literal.min_sigma_px = 0.0;
  const VisibilityScore before = ScoreVisibility(
      original, trainer.sfm_info(), AllViewsVisibility(t, trainer.gaussians(), literal));
  {  // Diagnostic table (printed only): which change buys what.
    Gaussians fixed_only = trainer.gaussians();
    std::vector<char> keep(fixed_only.size(), 0);
    fixed_only.Filter(keep);
    for (const auto& [margin, sigma, only_fixed] :
         {std::tuple{0.0, 0.5, false}, std::tuple{0.01, 0.5, false}, std::tuple{0.03, 0.0, false},
          std::tuple{0.0, 0.0, true}, std::tuple{0.01, 0.5, true}}) {
      VisibilityOptions vo;
      vo.occluder_depth_margin = margin;
      vo.min_sigma_px = sigma;
      const VisibilityScore s =
          ScoreVisibility(original, trainer.sfm_info(),
                          AllViewsVisibility(t, only_fixed ? fixed_only : trainer.gaussians(), vo));
      std::printf("margin %.2f min_sigma %.1f %s: precision %.3f recall %.3f\n", margin, sigma,
                  only_fixed ? "SfM Gaussians only" : "all Gaussians", s.precision(), s.recall());
    }
  }
  TrackExtensionOptions eo;
  std::vector<std::vector<float>> vis;
  const TrackExtensionReport report =
      ExtendTracks(trainer.gaussians(), trainer.sfm_info(), eo, &t.model, &vis);
  const VisibilityScore after = ScoreVisibility(original, trainer.sfm_info(), vis);
  std::printf(
      "visibility literal: precision %.3f recall %.3f (tp %zu fp %zu fn %zu)\n"
      "visibility default: precision %.3f recall %.3f (tp %zu fp %zu fn %zu)\n"
      "%zu observations added, track length %.3f -> %.3f, visibility %.2f ms/view\n",
      before.precision(), before.recall(), before.tp, before.fp, before.fn, after.precision(),
      after.recall(), after.tp, after.fp, after.fn, report.observations_added,
      report.mean_track_length_before, report.mean_track_length_after,
      report.visibility_ms_per_view);
  EXPECT_NO_THROW(t.model.Validate("extended"));
  EXPECT_GT(report.observations_added, 0u);
  EXPECT_GT(report.mean_track_length_after, report.mean_track_length_before);
  EXPECT_DOUBLE_EQ(report.mean_track_length_before, 2.0);
  EXPECT_GT(after.precision(), 0.82);
  EXPECT_GT(after.precision(), before.precision() - 0.01);
  EXPECT_GT(after.recall(), 0.7);
  EXPECT_GT(after.recall(), before.recall() + 0.15);
  // Every added observation is the exact projection in a new image.
  for (const auto& [id, point] : t.model.Points3D()) {
    EXPECT_LE(point.track.size(), t.model.Images().size());
    for (const auto& el : point.track) {
      EXPECT_LT(t.model.ReprojectionError(point, el), 1e-6);
    }
  }
}

TEST(TrackExtension, CappedTracksTakeViewsFromAllAround) {
  TestScene t = MakeScene(800);
  GaussianTrainer trainer(t.model, t.images, ShortTraining(20));
  trainer.Train();
  Reconstruction uncapped = t.model;
  TrackExtensionOptions eo;
  const TrackExtensionReport full =
      ExtendTracks(trainer.gaussians(), trainer.sfm_info(), eo, &uncapped);
  eo.max_track_length = 3;
  std::vector<std::vector<float>> vis, full_vis;
  Reconstruction reference = t.model;
  ExtendTracks(trainer.gaussians(), trainer.sfm_info(), TrackExtensionOptions(), &reference,
               &full_vis);
  const TrackExtensionReport capped =
      ExtendTracks(trainer.gaussians(), trainer.sfm_info(), eo, &t.model, &vis);
  EXPECT_GT(capped.observations_added, 0u);
  EXPECT_LT(capped.observations_added, full.observations_added);
  for (const auto& [id, point] : t.model.Points3D()) EXPECT_LE(point.track.size(), 3u);
  EXPECT_NO_THROW(t.model.Validate("capped"));
  // The visibility still comes in ascending image order.
  EXPECT_EQ(vis, full_vis);
  eo.max_track_length = 1;
  EXPECT_THROW(eo.Check(), Error);
}

TEST(TrackExtension, EarlyExitDoesNotChangeTheDecision) {
  const TestScene t = MakeScene(800);
  GaussianTrainer trainer(t.model, t.images, ShortTraining(20));
  trainer.Train();
  VisibilityOptions exit_early, full;
  full.stop_transmittance = 1e-6;
  const auto a = AllViewsVisibility(t, trainer.gaussians(), exit_early);
  const auto b = AllViewsVisibility(t, trainer.gaussians(), full);
  size_t visible = 0;
  for (size_t v = 0; v < a.size(); ++v) {
    for (size_t g = 0; g < a[v].size(); ++g) {
      ASSERT_EQ(a[v][g] > 0.5f, b[v][g] > 0.5f) << "view " << v << " gaussian " << g;
      visible += a[v][g] > 0.5f;
    }
  }
  EXPECT_GT(visible, a.size() * a[0].size() / 4);
}

TEST(TrackExtension, SameModelWithOneOrTwoThreads) {
  const TestScene t = MakeScene(800);
  GaussianTrainer trainer(t.model, t.images, ShortTraining(20));
  trainer.Train();
  const int saved = omp_get_max_threads();
  const size_t saved_work = raster_internal::MinParallelWork();
  raster_internal::MinParallelWork() = 1;  // The candidate checks really run in parallel.
  std::vector<Reconstruction> models;
  std::vector<size_t> added;
  for (int threads : {1, 2}) {
    omp_set_num_threads(threads);
    Reconstruction model = t.model;
    added.push_back(
        ExtendTracks(trainer.gaussians(), trainer.sfm_info(), TrackExtensionOptions(), &model)
            .observations_added);
    models.push_back(std::move(model));
  }
  omp_set_num_threads(saved);
  raster_internal::MinParallelWork() = saved_work;
  ASSERT_GT(added[0], 0u);
  EXPECT_EQ(added[0], added[1]);
  for (const auto& [id, image] : models[0].Images()) {
    const Image& other = models[1].GetImage(id);
    ASSERT_EQ(image.points2D.size(), other.points2D.size()) << "image " << id;
    for (size_t k = 0; k < image.points2D.size(); ++k) {
      EXPECT_EQ(image.points2D[k].xy, other.points2D[k].xy);
      EXPECT_EQ(image.points2D[k].point3D_id, other.points2D[k].point3D_id);
    }
  }
}

TEST(GaussianTrainer, SameSeedSameResultWithOneOrTwoThreads) {
  const TestScene t = MakeScene(400);
  GaussianTrainerOptions o = ShortTraining(10);
  o.densify_from = 6;
  o.densify_interval = 4;
  o.densify_grad_threshold = 1e-5;  // Make densification happen.
  o.seed = 3;
  const int saved = omp_get_max_threads();
  const size_t saved_work = raster_internal::MinParallelWork();
  raster_internal::MinParallelWork() = 1;  // Every region really runs in parallel.
  std::vector<Gaussians> results;
  for (int threads : {1, 2}) {
    omp_set_num_threads(threads);
    GaussianTrainer trainer(t.model, t.images, o);
    trainer.Train();
    results.push_back(trainer.gaussians());
  }
  omp_set_num_threads(saved);
  raster_internal::MinParallelWork() = saved_work;
  ASSERT_GT(results[0].num_trainable(), t.model.Points3D().size()) << "nothing densified";
  ASSERT_EQ(results[0].size(), results[1].size());
  EXPECT_EQ(results[0].mean, results[1].mean);
  EXPECT_EQ(results[0].log_scale, results[1].log_scale);
  EXPECT_EQ(results[0].quat, results[1].quat);
  EXPECT_EQ(results[0].opacity_logit, results[1].opacity_logit);
  EXPECT_EQ(results[0].sh, results[1].sh);
}

}  // namespace
}  // namespace densesfm
