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

TEST(RefinementLoop, RefineThenBundleAdjustBeatsBundleAdjustmentAlone) {
  const SyntheticScene scene = GenerateSyntheticScene(refinement_test::SceneOptions());
  const std::vector<cv::Mat> images = refinement_test::ImagesById(scene);
  const Reconstruction gt = refinement_test::MakeGtTracks(scene, 120, 3, 6, 21);
  Reconstruction noisy = gt;
  refinement_test::PerturbKeypoints(1.0, 22, &noisy);

  IterativeRefinementOptions options;
  // Triangulation task: poses and intrinsics stay fixed.
  options.bundle_adjustment.refine_poses = false;
  options.bundle_adjustment.refine_focal_length = false;
  options.bundle_adjustment.refine_extra_params = false;
  options.bundle_adjustment.num_threads = 2;

  Reconstruction baseline = noisy;
  BundleAdjustmentOptions ba = options.bundle_adjustment;
  ba.filter_max_reproj_error = 3.0;
  RunBundleAdjustment(ba, &baseline);

  Reconstruction refined = noisy;
  const IterativeRefinementSummary summary = RunIterativeRefinement(
      options, [&](image_t id) { return images.at(id); }, &refined);
  ASSERT_EQ(summary.refinement.size(), 2u);
  ASSERT_EQ(summary.bundle_adjustment.size(), 2u);
  EXPECT_GT(summary.feature_seconds, 0.0);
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

  Reconstruction empty;
  IterativeRefinementOptions none;
  none.num_iterations = 0;
  EXPECT_TRUE(RunIterativeRefinement(none, {}, &empty).refinement.empty());
  EXPECT_THROW(RunIterativeRefinement(options, {}, nullptr), Error);
}

}  // namespace
}  // namespace densesfm
