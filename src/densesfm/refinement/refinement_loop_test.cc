#include "densesfm/refinement/refinement_loop.h"

#include <cstdio>

#include <gtest/gtest.h>

#include "densesfm/refinement/refinement_test_util.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

// Mean distance of the points to the surface seen along the ray of their
// first observation's projection.
double MeanSurfaceDistance(const SyntheticScene& scene, const Reconstruction& model) {
  double sum = 0.0;
  size_t count = 0;
  for (const auto& [point_id, point] : model.Points3D()) {
    const Image& image = model.GetImage(point.track[0].image_id);
    Eigen::Vector2d xy;
    if (!model.CameraOf(image).ProjectPoint(image.cam_from_world * point.xyz, &xy)) continue;
    const auto hit = scene.CastRay(image.image_id, xy);
    if (!hit) continue;
    sum += (*hit - point.xyz).norm();
    ++count;
  }
  return count > 0 ? sum / static_cast<double>(count) : 0.0;
}

// The paper's kernelized matcher in place of the default ray refinement.
IterativeRefinementOptions KernelRefinementOptions() {
  IterativeRefinementOptions options;
  options.refine_tracks = true;
  options.ray_refinement = false;
  return options;
}

// Default options with known poses: tracks whose points sit off the surface
// along the reference ray (as extension leaves them) end on it, each track
// consistent with its point.
TEST(RefinementLoop, DefaultRayRefinementPutsKnownPoseTracksOnTheSurface) {
  const SyntheticScene scene = GenerateSyntheticScene(refinement_test::SceneOptions());
  const std::vector<cv::Mat> images = refinement_test::ImagesById(scene);
  Reconstruction model = refinement_test::MakeGtTracks(scene, 600, 3, 6, 41);
  refinement_test::ShiftPointsAlongReferenceRays(0.03, 42, &model);
  const double before = refinement_test::Median(refinement_test::QueryErrors(scene, model));
  IterativeRefinementOptions options;
  options.known_poses = true;
  options.bundle_adjustment.num_threads = 2;
  const IterativeRefinementSummary summary = RunIterativeRefinement(
      options, [&](image_t id) { return images.at(id); }, &model);
  ASSERT_EQ(summary.iterations.size(), 2u);
  EXPECT_GT(summary.iterations[0].ray.num_refined, 500u);
  EXPECT_EQ(summary.iterations[0].refinement.num_tracks, 0u);  // Kernelized matcher off.
  const double after = refinement_test::Median(refinement_test::QueryErrors(scene, model));
  std::printf("ray refinement loop: median query error %.3f -> %.3f px; %s\n", before, after,
              summary.iterations[0].ray.Report().c_str());
  EXPECT_GT(before, 0.2);
  EXPECT_LT(after, 0.1);
  EXPECT_LT(model.ComputeMeanReprojectionError(), 0.05);
}

TEST(RefinementLoop, RefineThenBundleAdjustBeatsBundleAdjustmentAlone) {
  const SyntheticScene scene = GenerateSyntheticScene(refinement_test::SceneOptions());
  const std::vector<cv::Mat> images = refinement_test::ImagesById(scene);
  const Reconstruction gt = refinement_test::MakeGtTracks(scene, 120, 3, 6, 21);
  Reconstruction noisy = gt;
  refinement_test::PerturbKeypoints(1.0, 22, &noisy);

  IterativeRefinementOptions options = KernelRefinementOptions();
  // Triangulation task: poses and intrinsics stay fixed.
  options.known_poses = true;
  options.bundle_adjustment.num_threads = 2;

  Reconstruction baseline = noisy;
  BundleAdjustmentOptions ba = options.BundleAdjustmentForIteration(1);
  EXPECT_EQ(ba.filter_max_reproj_error, 3.0);
  RunBundleAdjustment(ba, &baseline);

  Reconstruction refined = noisy;
  int callbacks = 0;
  const IterativeRefinementSummary summary = RunIterativeRefinement(
      options, [&](image_t id) { return images.at(id); }, &refined, {},
      [&](int iteration, const IterationSummary&) { EXPECT_EQ(iteration, callbacks++); });
  EXPECT_EQ(callbacks, 2);
  ASSERT_EQ(summary.refinement.size(), 2u);
  ASSERT_EQ(summary.iterations.size(), 2u);
  EXPECT_GE(summary.bundle_adjustment.size(), 2u);
  EXPECT_GT(summary.feature_seconds, 0.0);
  EXPECT_GT(summary.feature_bytes, 0u);
  EXPECT_EQ(summary.before.num_points, 120u);
  EXPECT_NEAR(summary.before.mean_reprojection_error, noisy.ComputeMeanReprojectionError(), 1e-12);
  for (const IterationSummary& it : summary.iterations) {
    EXPECT_GE(it.num_refiner_rounds, 1);
    EXPECT_LE(it.num_refiner_rounds, options.max_refiner_rounds);
    EXPECT_GT(it.bundle_adjustment_seconds, 0.0);
    EXPECT_GT(it.num_retriangulated, 0u);
  }
  EXPECT_EQ(summary.iterations[1].after.num_points, refined.Points3D().size());
  EXPECT_EQ(summary.iterations[1].after.num_observations, refined.NumObservations());
  EXPECT_LT(summary.iterations[0].after.mean_reprojection_error,
            summary.before.mean_reprojection_error);
  // Known poses: poses and intrinsics are bit-identical.
  for (const auto& [image_id, image] : refined.Images()) {
    const Image& original = noisy.GetImage(image_id);
    EXPECT_EQ(image.cam_from_world.rotation.coeffs(), original.cam_from_world.rotation.coeffs());
    EXPECT_EQ(image.cam_from_world.translation, original.cam_from_world.translation);
  }
  for (const auto& [camera_id, camera] : refined.Cameras()) {
    EXPECT_EQ(camera.params, noisy.GetCamera(camera_id).params);
  }
  // The second iteration starts from refined keypoints: it moves them less.
  EXPECT_LT(summary.refinement[1].mean_movement_px, summary.refinement[0].mean_movement_px);

  const double baseline_error = baseline.ComputeMeanReprojectionError();
  const double refined_error = refined.ComputeMeanReprojectionError();
  const double baseline_distance = MeanSurfaceDistance(scene, baseline);
  const double refined_distance = MeanSurfaceDistance(scene, refined);
  std::printf("BA only: %zu points, reprojection %.3f px, surface distance %.4f\n",
              baseline.Points3D().size(), baseline_error, baseline_distance);
  std::printf("refine+BA x2: %zu points, reprojection %.3f px, surface distance %.4f\n",
              refined.Points3D().size(), refined_error, refined_distance);
  EXPECT_LT(refined_error, 0.6 * baseline_error);
  EXPECT_LT(refined_distance, baseline_distance);
  EXPECT_GT(refined.Points3D().size(), 100u);
}

TEST(RefinementLoop, ComparesErrorsOnTheObservationsBothModelsHold) {
  const SyntheticScene scene = GenerateSyntheticScene(refinement_test::SceneOptions());
  const Reconstruction gt = refinement_test::MakeGtTracks(scene, 40, 3, 6, 21);
  Reconstruction noisy = gt;
  refinement_test::PerturbKeypoints(1.0, 22, &noisy);
  const ObservationErrors before = ComputeObservationErrors(noisy);

  // "After": the exact keypoints, without one point (as a filter would).
  Reconstruction after = gt;
  const point3D_t removed = after.Points3D().begin()->first;
  after.DeletePoint3D(removed);
  const SharedObservationErrors shared = CompareObservationErrors(before, after);
  EXPECT_EQ(shared.num_observations, after.NumObservations());
  double sum = 0.0;
  size_t count = 0;
  for (const auto& [id, point] : noisy.Points3D()) {
    if (id == removed) continue;
    for (const TrackElement& element : point.track) {
      sum += noisy.ReprojectionError(point, element);
      ++count;
    }
  }
  EXPECT_NEAR(shared.mean_before_px, sum / static_cast<double>(count), 1e-5);
  EXPECT_GT(shared.mean_before_px, 0.3);
  EXPECT_NEAR(shared.mean_after_px, after.ComputeMeanReprojectionError(), 1e-12);
  EXPECT_LT(shared.mean_after_px, 0.1 * shared.mean_before_px);
  // Observations the earlier model did not hold do not enter.
  EXPECT_EQ(CompareObservationErrors(ObservationErrors(), after).num_observations, 0u);
}

TEST(RefinementLoop, PhotometricPolishAloneRefinesAndReports) {
  const SyntheticScene scene = GenerateSyntheticScene(refinement_test::SceneOptions(5));
  const std::vector<cv::Mat> images = refinement_test::ImagesById(scene);
  const Reconstruction gt = refinement_test::MakeGtTracks(scene, 1500, 3, 5, 31);
  Reconstruction noisy = gt;
  refinement_test::PerturbKeypoints(0.7, 32, &noisy);
  IterativeRefinementOptions options;
  options.known_poses = true;
  options.num_iterations = 1;
  options.refine_tracks = false;
  options.ray_refinement = false;
  options.photometric_polish = true;
  options.polish.max_affine_residual_px = 3.0;  // Neighbours carry the same noise.
  options.bundle_adjustment.num_threads = 2;
  Reconstruction baseline = noisy;
  RunBundleAdjustment(options.BundleAdjustmentForIteration(0), &baseline);
  Reconstruction polished = noisy;
  const IterativeRefinementSummary summary = RunIterativeRefinement(
      options, [&](image_t id) { return images.at(id); }, &polished);
  ASSERT_EQ(summary.iterations.size(), 1u);
  const PhotometricPolishStats& polish = summary.iterations[0].polish;
  EXPECT_GT(polish.num_aligned, polish.num_queries / 2);
  EXPECT_GT(polish.mean_shift_px, 0.3);
  EXPECT_GT(summary.iterations[0].num_retriangulated, 0u);
  EXPECT_EQ(summary.feature_bytes, 0u);  // No feature maps without the matcher.
  const double baseline_distance = MeanSurfaceDistance(scene, baseline);
  const double polished_distance = MeanSurfaceDistance(scene, polished);
  std::printf("BA only: reprojection %.3f px, surface distance %.4f; polish+BA: %.3f px, %.4f\n",
              baseline.ComputeMeanReprojectionError(), baseline_distance,
              polished.ComputeMeanReprojectionError(), polished_distance);
  // The references keep their noise, so the error drops by less than with the matcher.
  EXPECT_LT(polished.ComputeMeanReprojectionError(), 0.7 * baseline.ComputeMeanReprojectionError());
  EXPECT_LT(polished_distance, baseline_distance);
}

TEST(RefinementLoop, RetriangulationRecoversPointsFromExactKeypoints) {
  const SyntheticScene scene = GenerateSyntheticScene(refinement_test::SceneOptions());
  const Reconstruction gt = refinement_test::MakeGtTracks(scene, 30, 3, 5, 4);
  Reconstruction model = gt;
  for (const auto& [point_id, point] : gt.Points3D()) {
    model.GetPoint3D(point_id).xyz += Eigen::Vector3d(0.05, -0.03, 0.02);
  }
  EXPECT_EQ(RetriangulatePoints(&model), 30u);
  for (const auto& [point_id, point] : gt.Points3D()) {
    EXPECT_LT((model.GetPoint3D(point_id).xyz - point.xyz).norm(), 1e-6);
  }
  // Already optimal positions stay.
  EXPECT_EQ(RetriangulatePoints(&model), 0u);
  EXPECT_THROW(RetriangulatePoints(nullptr), Error);
}

TEST(RefinementLoop, StopsEarlyWhenKeypointsStopMoving) {
  const SyntheticScene scene = GenerateSyntheticScene(refinement_test::SceneOptions());
  const std::vector<cv::Mat> images = refinement_test::ImagesById(scene);
  Reconstruction model = refinement_test::MakeGtTracks(scene, 20, 3, 4, 8);
  IterativeRefinementOptions options = KernelRefinementOptions();
  options.num_iterations = 3;
  options.run_bundle_adjustment = false;
  options.min_mean_movement_px = 1e6;  // Any movement is "small".
  const IterativeRefinementSummary summary = RunIterativeRefinement(
      options, [&](image_t id) { return images.at(id); }, &model);
  EXPECT_EQ(summary.iterations.size(), 1u);
  EXPECT_TRUE(summary.stopped_early);
  EXPECT_TRUE(summary.bundle_adjustment.empty());
}

TEST(RefinementLoop, KnownPosesFixIntrinsics) {
  IterativeRefinementOptions options;
  options.known_poses = true;
  const BundleAdjustmentOptions ba = options.BundleAdjustmentForIteration(0);
  EXPECT_FALSE(ba.refine_poses);
  EXPECT_FALSE(ba.refine_focal_length);
  EXPECT_FALSE(ba.refine_principal_point);
  EXPECT_FALSE(ba.refine_extra_params);
  EXPECT_TRUE(ba.refine_points);
  EXPECT_EQ(ba.filter_max_reproj_error, 4.0);
}

TEST(RefinementLoop, WindowScheduleAndOptionsCheck) {
  IterativeRefinementOptions options;
  EXPECT_NO_THROW(options.Check());
  EXPECT_EQ(options.RefinementForIteration(0).matcher.search_window, 15);
  EXPECT_EQ(options.RefinementForIteration(1).matcher.search_window, 11);
  EXPECT_EQ(options.RefinementForIteration(0).matcher.reference_window, 7);
  EXPECT_EQ(options.RefinementForIteration(1).matcher.reference_window, 3);
  EXPECT_EQ(options.RefinementForIteration(5).matcher.reference_window, 3);  // Last reused.
  EXPECT_EQ(options.FilterThresholdForIteration(0), 4.0);
  EXPECT_EQ(options.FilterThresholdForIteration(1), 3.0);
  EXPECT_EQ(options.bundle_adjustment.loss, BundleAdjustmentOptions::Loss::kCauchy);

  const auto expect_invalid = [](auto modify) {
    IterativeRefinementOptions bad;
    modify(bad);
    EXPECT_THROW(bad.Check(), Error);
  };
  expect_invalid([](IterativeRefinementOptions& o) { o.num_iterations = -1; });
  expect_invalid([](IterativeRefinementOptions& o) { o.search_windows.clear(); });
  expect_invalid([](IterativeRefinementOptions& o) { o.reference_windows = {7, 4}; });
  expect_invalid([](IterativeRefinementOptions& o) { o.filter_max_reproj_errors = {4.0, 0.0}; });
  expect_invalid([](IterativeRefinementOptions& o) { o.refinement.max_bag_size = 0; });
  expect_invalid([](IterativeRefinementOptions& o) { o.max_refiner_rounds = 0; });
  expect_invalid([](IterativeRefinementOptions& o) { o.refiner_stop_ratio = -1.0; });

  Reconstruction empty;
  IterativeRefinementOptions none;
  none.num_iterations = 0;
  EXPECT_TRUE(RunIterativeRefinement(none, {}, &empty).refinement.empty());
  EXPECT_THROW(RunIterativeRefinement(options, {}, nullptr), Error);
}

}  // namespace
}  // namespace densesfm
