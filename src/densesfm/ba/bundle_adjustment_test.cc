#include "densesfm/ba/bundle_adjustment.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <random>
#include <set>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "densesfm/scene/rigid3.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

struct RingSceneOptions {
  int num_images = 8;
  int num_points = 300;
  CameraModelId model = CameraModelId::kPinhole;
  double extra = 0.0;    // First distortion coefficient.
  double focal_y = 0.0;  // fy of models with two focal lengths (0: as fx).
  Eigen::Vector2d principal_offset = Eigen::Vector2d::Zero();  // From the image centre.
  uint64_t seed = 1;
};

// Points in a cube seen by a ring of cameras; exact observations in every
// image where the point projects inside the frame.
Reconstruction MakeRingScene(const RingSceneOptions& options) {
  Reconstruction rec;
  Camera camera = Camera::Create(1, options.model, 600.0, 800, 600);
  if (!camera.ExtraParamsIdxs().empty()) camera.params[camera.ExtraParamsIdxs()[0]] = options.extra;
  if (options.focal_y > 0.0 && camera.FocalLengthIdxs().size() == 2) {
    camera.params[camera.FocalLengthIdxs()[1]] = options.focal_y;
  }
  const std::vector<int> principal = camera.PrincipalPointIdxs();
  camera.params[principal[0]] += options.principal_offset.x();
  camera.params[principal[1]] += options.principal_offset.y();
  rec.AddCamera(camera);
  for (int i = 0; i < options.num_images; ++i) {
    const double angle = 2.0 * M_PI * i / options.num_images;
    const Eigen::Vector3d centre(6.0 * std::cos(angle), 6.0 * std::sin(angle),
                                 0.5 * std::sin(3 * angle));
    Image image;
    image.image_id = static_cast<image_t>(i + 1);
    image.name = "img" + std::to_string(i) + ".png";
    image.camera_id = 1;
    image.cam_from_world = LookAt(centre, Eigen::Vector3d::Zero());
    rec.AddImage(image);
  }
  std::mt19937_64 rng(options.seed);
  std::uniform_real_distribution<double> uniform(-1.5, 1.5);
  for (int p = 0; p < options.num_points; ++p) {
    const Eigen::Vector3d xyz(uniform(rng), uniform(rng), uniform(rng));
    std::vector<TrackElement> track;
    for (const auto& [image_id, image_const] : rec.Images()) {
      Image& image = rec.GetImage(image_id);
      Eigen::Vector2d xy;
      if (!rec.GetCamera(1).ProjectPoint(image.cam_from_world * xyz, &xy)) continue;
      if (xy.x() < 0 || xy.y() < 0 || xy.x() > 800 || xy.y() > 600) continue;
      Point2D p2;
      p2.xy = xy;
      image.points2D.push_back(p2);
      track.push_back({image_id, static_cast<point2D_t>(image.points2D.size() - 1)});
    }
    if (track.size() >= 2) rec.AddPoint3D(xyz, track);
  }
  return rec;
}

// Rotates by up to `angle` rad about a random axis and shifts the centre by
// up to `shift`; points get Gaussian noise of `point_sigma`.
void Perturb(Reconstruction* rec, double angle, double shift, double point_sigma, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  for (auto& [image_id, image_const] : rec->Images()) {
    Image& image = rec->GetImage(image_id);
    const Eigen::Vector3d axis =
        Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    const Eigen::Vector3d centre =
        image.ProjectionCenter() +
        shift * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    image.cam_from_world.rotation =
        (Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis)) * image.cam_from_world.rotation)
            .normalized();
    image.cam_from_world.translation = -(image.cam_from_world.rotation * centre);
  }
  for (auto& [point_id, point_const] : rec->Points3D()) {
    Point3D& point = rec->GetPoint3D(point_id);
    point.xyz += point_sigma * Eigen::Vector3d(normal(rng), normal(rng), normal(rng));
  }
}

struct AlignedErrors {
  double max_rotation_rad = 0.0;
  double max_centre = 0.0;
  double max_point = 0.0;
};

// Errors of `rec` against `gt` after the similarity that best maps the
// estimated camera centres onto the true ones.
AlignedErrors CompareAligned(const Reconstruction& rec, const Reconstruction& gt) {
  std::vector<Eigen::Vector3d> src, dst;
  for (const auto& [id, image] : rec.Images()) {
    src.push_back(image.ProjectionCenter());
    dst.push_back(gt.GetImage(id).ProjectionCenter());
  }
  Sim3d gt_from_rec;
  EXPECT_TRUE(EstimateSim3d(src, dst, &gt_from_rec));
  AlignedErrors errors;
  for (const auto& [id, image] : rec.Images()) {
    const Rigid3d aligned = gt_from_rec.TransformPose(image.cam_from_world);
    const Image& gt_image = gt.GetImage(id);
    errors.max_rotation_rad =
        std::max(errors.max_rotation_rad,
                 aligned.rotation.angularDistance(gt_image.cam_from_world.rotation));
    errors.max_centre = std::max(
        errors.max_centre, (aligned.Inverse().translation - gt_image.ProjectionCenter()).norm());
  }
  for (const auto& [id, point] : rec.Points3D()) {
    if (!gt.Points3D().contains(id)) continue;
    errors.max_point =
        std::max(errors.max_point, (gt_from_rec * point.xyz - gt.GetPoint3D(id).xyz).norm());
  }
  return errors;
}

BundleAdjustmentOptions TestOptions() {
  BundleAdjustmentOptions options;
  options.num_threads = 2;
  options.function_tolerance = 1e-12;
  options.gradient_tolerance = 1e-14;
  options.parameter_tolerance = 1e-12;
  options.max_num_iterations = 200;
  return options;
}

TEST(BundleAdjustment, RecoversGroundTruthWithFixedIntrinsics) {
  const Reconstruction gt = MakeRingScene({});
  Reconstruction rec = gt;
  Perturb(&rec, 0.03, 0.05, 0.03, 7);
  const Reconstruction initial = rec;

  BundleAdjustmentOptions options = TestOptions();
  options.refine_focal_length = false;
  options.refine_extra_params = false;
  const BundleAdjustmentSummary summary = RunBundleAdjustment(options, &rec);
  SCOPED_TRACE(summary.Report());
  EXPECT_TRUE(summary.converged);
  EXPECT_GT(summary.initial_mean_reproj_error, 1.0);
  EXPECT_LT(summary.final_mean_reproj_error, 1e-6);
  EXPECT_EQ(summary.filter.num_observations_removed, 0u);
  EXPECT_EQ(summary.num_residuals, gt.NumObservations());

  const AlignedErrors errors = CompareAligned(rec, gt);
  EXPECT_LT(errors.max_rotation_rad, 1e-8);
  EXPECT_LT(errors.max_centre, 1e-7);
  EXPECT_LT(errors.max_point, 1e-7);

  // Gauge: the pose of the first gauge image and one translation coordinate
  // of the second did not move at all; the camera was not touched.
  ASSERT_NE(summary.gauge_image_id1, kInvalidImageId);
  ASSERT_NE(summary.gauge_image_id2, kInvalidImageId);
  const Rigid3d& fixed = rec.GetImage(summary.gauge_image_id1).cam_from_world;
  const Rigid3d& fixed_initial = initial.GetImage(summary.gauge_image_id1).cam_from_world;
  EXPECT_EQ(fixed.translation, fixed_initial.translation);
  EXPECT_LT(fixed.rotation.angularDistance(fixed_initial.rotation), 1e-15);
  const int coord = summary.gauge_translation_coord;
  EXPECT_EQ(rec.GetImage(summary.gauge_image_id2).cam_from_world.translation[coord],
            initial.GetImage(summary.gauge_image_id2).cam_from_world.translation[coord]);
  EXPECT_EQ(rec.GetCamera(1).params, gt.GetCamera(1).params);
  // Opposite cameras on the ring are the farthest pair.
  EXPECT_NEAR((rec.GetImage(summary.gauge_image_id1).ProjectionCenter() -
               rec.GetImage(summary.gauge_image_id2).ProjectionCenter())
                  .norm(),
              12.0, 0.5);
  EXPECT_NO_THROW(rec.Validate("ba result"));
}

TEST(BundleAdjustment, RecoversFocalLengthAndDistortion) {
  RingSceneOptions scene;
  scene.model = CameraModelId::kSimpleRadial;
  scene.extra = -0.05;
  scene.num_images = 10;
  const Reconstruction gt = MakeRingScene(scene);
  Reconstruction rec = gt;
  Perturb(&rec, 0.02, 0.03, 0.02, 11);
  rec.GetCamera(1).params[0] *= 1.02;
  rec.GetCamera(1).params[3] = 0.0;

  const BundleAdjustmentSummary summary = RunBundleAdjustment(TestOptions(), &rec);
  SCOPED_TRACE(summary.Report());
  EXPECT_LT(summary.final_mean_reproj_error, 1e-6);
  // Focal length and distortion are invariant under the gauge similarity.
  EXPECT_NEAR(rec.GetCamera(1).params[0], 600.0, 1e-5);
  EXPECT_NEAR(rec.GetCamera(1).params[3], -0.05, 1e-8);
  // The principal point stays fixed by default.
  EXPECT_EQ(rec.GetCamera(1).params[1], 400.0);
  EXPECT_EQ(rec.GetCamera(1).params[2], 300.0);
  const AlignedErrors errors = CompareAligned(rec, gt);
  EXPECT_LT(errors.max_rotation_rad, 1e-8);
  EXPECT_LT(errors.max_centre, 1e-7);
  EXPECT_LT(errors.max_point, 1e-7);
}

TEST(BundleAdjustment, SeparateFocalLengthsScaleTogetherUnlessTheAspectRatioIsRefined) {
  RingSceneOptions scene;
  scene.focal_y = 612.0;
  const Reconstruction gt = MakeRingScene(scene);
  Reconstruction rec = gt;
  Perturb(&rec, 0.01, 0.02, 0.02, 23);
  rec.GetCamera(1).params[0] *= 1.03;  // PINHOLE: fx, fy, cx, cy.
  rec.GetCamera(1).params[1] *= 1.03;
  const BundleAdjustmentSummary summary = RunBundleAdjustment(TestOptions(), &rec);
  SCOPED_TRACE(summary.Report());
  EXPECT_TRUE(summary.converged);
  EXPECT_LT(summary.final_mean_reproj_error, 1e-6);
  EXPECT_NEAR(rec.GetCamera(1).params[0], 600.0, 1e-5);
  EXPECT_NEAR(rec.GetCamera(1).params[1], 612.0, 1e-5);
  EXPECT_NEAR(rec.GetCamera(1).params[1] / rec.GetCamera(1).params[0], 612.0 / 600.0, 1e-12);
  EXPECT_EQ(rec.GetCamera(1).params[2], 400.0);  // Principal point fixed by default.

  // With the principal point free as well, the aspect ratio still holds.
  rec = gt;
  Perturb(&rec, 0.01, 0.02, 0.02, 29);
  rec.GetCamera(1).params[0] *= 0.98;
  rec.GetCamera(1).params[1] *= 0.98;
  BundleAdjustmentOptions options = TestOptions();
  options.refine_principal_point = true;
  const BundleAdjustmentSummary summary2 = RunBundleAdjustment(options, &rec);
  SCOPED_TRACE(summary2.Report());
  EXPECT_LT(summary2.final_mean_reproj_error, 1e-6);
  EXPECT_NEAR(rec.GetCamera(1).params[1] / rec.GetCamera(1).params[0], 612.0 / 600.0, 1e-12);
  EXPECT_NEAR(rec.GetCamera(1).params[0], 600.0, 1e-4);
  EXPECT_NEAR(rec.GetCamera(1).params[2], 400.0, 1e-4);

  // With the aspect ratio refined, square pixels to start with reach both.
  rec = gt;
  Perturb(&rec, 0.01, 0.02, 0.02, 31);
  rec.GetCamera(1).params[0] = rec.GetCamera(1).params[1] = 590.0;
  options = TestOptions();
  options.refine_aspect_ratio = true;
  const BundleAdjustmentSummary summary3 = RunBundleAdjustment(options, &rec);
  SCOPED_TRACE(summary3.Report());
  EXPECT_LT(summary3.final_mean_reproj_error, 1e-6);
  EXPECT_NEAR(rec.GetCamera(1).params[0], 600.0, 1e-5);
  EXPECT_NEAR(rec.GetCamera(1).params[1], 612.0, 1e-5);
}

// The dense-track case: observations that determine an off-centre principal
// point recover it through the weak prior toward the centre; a strong prior
// (the narrow-field case, where data does not determine it) holds it there.
TEST(BundleAdjustment, PrincipalPointIsRecoveredThroughItsPrior) {
  RingSceneOptions scene;
  scene.model = CameraModelId::kSimpleRadial;
  scene.principal_offset = {12.0, -9.0};
  scene.num_points = 600;
  const Reconstruction gt = MakeRingScene(scene);
  BundleAdjustmentOptions options = TestOptions();
  options.refine_principal_point = true;
  options.principal_point_prior_px = 10.0;
  // This ring determines cy only weakly (cameras at nearly one height all
  // look at the centre: cy trades off against their tilt), so the weak prior
  // is 100 px here; 10 px already holds cy 4 px short of the truth.
  for (const double prior : {100.0, 1e-3}) {
    Reconstruction rec = gt;
    Perturb(&rec, 0.01, 0.02, 0.02, 31);
    rec.GetCamera(1).params[1] = 400.0;  // SIMPLE_RADIAL: f, cx, cy, k.
    rec.GetCamera(1).params[2] = 300.0;
    options.principal_point_prior_px = prior;
    const BundleAdjustmentSummary summary = RunBundleAdjustment(options, &rec);
    SCOPED_TRACE(summary.Report());
    if (prior > 1.0) {
      EXPECT_LT(summary.final_mean_reproj_error, 1e-3);
      EXPECT_NEAR(rec.GetCamera(1).params[1], 412.0, 0.1);
      EXPECT_NEAR(rec.GetCamera(1).params[2], 291.0, 0.1);
      EXPECT_LT(CompareAligned(rec, gt).max_rotation_rad, 3e-4);
    } else {
      EXPECT_NEAR(rec.GetCamera(1).params[1], 400.0, 0.01);
      EXPECT_NEAR(rec.GetCamera(1).params[2], 300.0, 0.01);
    }
  }
  options.principal_point_prior_px = -1.0;
  Reconstruction rec = gt;
  EXPECT_THROW(RunBundleAdjustment(options, &rec), Error);
}

TEST(BundleAdjustment, ConstantImagesFixTheGaugeAndPointsOnlyKeepsPoses) {
  const Reconstruction gt = MakeRingScene({});
  Reconstruction rec = gt;
  Perturb(&rec, 0.0, 0.0, 0.03, 3);  // Only points are wrong.
  const Reconstruction initial = rec;
  BundleAdjustmentOptions options = TestOptions();
  options.refine_poses = false;
  options.refine_focal_length = false;
  options.refine_extra_params = false;
  const BundleAdjustmentSummary summary = RunBundleAdjustment(options, &rec);
  SCOPED_TRACE(summary.Report());
  EXPECT_EQ(summary.gauge_image_id1, kInvalidImageId);
  for (const auto& [id, image] : rec.Images()) {
    EXPECT_EQ(image.cam_from_world.translation, initial.GetImage(id).cam_from_world.translation);
  }
  for (const auto& [id, point] : rec.Points3D()) {
    EXPECT_LT((point.xyz - gt.GetPoint3D(id).xyz).norm(), 1e-9);
  }

  // Two constant images at their true poses: no extra gauge, and the result
  // is the ground truth itself, without any alignment.
  rec = gt;
  Perturb(&rec, 0.02, 0.03, 0.03, 5);
  rec.GetImage(1).cam_from_world = gt.GetImage(1).cam_from_world;
  rec.GetImage(5).cam_from_world = gt.GetImage(5).cam_from_world;
  options.refine_poses = true;
  options.constant_image_ids = {1, 5};
  const BundleAdjustmentSummary summary2 = RunBundleAdjustment(options, &rec);
  SCOPED_TRACE(summary2.Report());
  EXPECT_EQ(summary2.gauge_image_id1, kInvalidImageId);
  for (const auto& [id, image] : rec.Images()) {
    EXPECT_LT((image.ProjectionCenter() - gt.GetImage(id).ProjectionCenter()).norm(), 1e-7);
  }
}

TEST(BundleAdjustment, SplitProblemWithFixedCamerasEqualsOneProblem) {
  const Reconstruction gt = MakeRingScene({});
  Reconstruction one = gt;
  Perturb(&one, 0.0, 0.0, 0.05, 13);
  Reconstruction split = one;
  BundleAdjustmentOptions options = TestOptions();
  options.refine_poses = false;
  options.refine_focal_length = false;
  options.refine_extra_params = false;
  const BundleAdjustmentSummary whole = RunBundleAdjustment(options, &one);
  options.max_problem_observations = gt.NumObservations() / 5;
  const BundleAdjustmentSummary parts = RunBundleAdjustment(options, &split);
  SCOPED_TRACE(parts.Report());
  EXPECT_EQ(whole.num_point_problems, 0);
  EXPECT_GE(parts.num_point_problems, 5);
  EXPECT_EQ(parts.num_joint_points, 0u);
  EXPECT_EQ(parts.num_residuals, whole.num_residuals);
  EXPECT_EQ(parts.num_points, whole.num_points);
  EXPECT_EQ(parts.num_images, whole.num_images);
  EXPECT_TRUE(parts.converged);
  EXPECT_NEAR(parts.final_cost, whole.final_cost, 1e-9);
  // Points are independent once the cameras are fixed: the same solution.
  for (const auto& [id, point] : split.Points3D()) {
    EXPECT_LT((point.xyz - one.GetPoint3D(id).xyz).norm(), 1e-9);
    EXPECT_LT((point.xyz - gt.GetPoint3D(id).xyz).norm(), 1e-9);
  }
}

TEST(BundleAdjustment, SplitProblemAdjustsCamerasOnASubsetAndSolvesEveryPoint) {
  RingSceneOptions scene;
  scene.num_points = 1200;
  const Reconstruction gt = MakeRingScene(scene);
  Reconstruction rec = gt;
  Perturb(&rec, 0.03, 0.05, 0.03, 17);
  BundleAdjustmentOptions options = TestOptions();
  options.refine_focal_length = false;
  options.refine_extra_params = false;
  // One problem over the same start, only to read the cost it starts from.
  Reconstruction whole_start = rec;
  BundleAdjustmentOptions one_iteration = options;
  one_iteration.max_num_iterations = 1;
  const double start_cost = RunBundleAdjustment(one_iteration, &whole_start).initial_cost;
  options.max_problem_observations = gt.NumObservations() / 4;
  const BundleAdjustmentSummary summary = RunBundleAdjustment(options, &rec);
  SCOPED_TRACE(summary.Report());
  EXPECT_TRUE(summary.converged);
  // The reported start is the whole model's cost before the cameras moved,
  // not the points-only problems' costs after.
  EXPECT_NEAR(summary.initial_cost, start_cost, 1e-9 * start_cost);
  EXPECT_NE(summary.gauge_image_id1, kInvalidImageId);
  EXPECT_GT(summary.num_joint_points, 0u);
  EXPECT_LT(summary.num_joint_points, rec.Points3D().size() / 3);
  EXPECT_GE(summary.num_point_problems, 3);
  EXPECT_EQ(summary.num_residuals, gt.NumObservations());
  EXPECT_EQ(summary.num_points, gt.Points3D().size());
  // Exact observations: the subset fixes the cameras exactly, and every
  // point, in the subset or not, ends at its true position.
  EXPECT_LT(summary.final_mean_reproj_error, 1e-6);
  const AlignedErrors errors = CompareAligned(rec, gt);
  EXPECT_LT(errors.max_rotation_rad, 1e-8);
  EXPECT_LT(errors.max_centre, 1e-7);
  EXPECT_LT(errors.max_point, 1e-7);
  EXPECT_NO_THROW(rec.Validate("split ba result"));
}

// A split solve whose cameras fit the subset but not the other points raises
// the total cost; it is undone, and the model is exactly the one it started
// from. Here the subset's observations in one image are shifted by 15 px, so
// the joint problem moves that camera and every other point then fits it worse.
TEST(BundleAdjustment, SplitSolveThatRaisesTheCostIsUndone) {
  RingSceneOptions scene;
  scene.num_points = 1200;
  Reconstruction start = MakeRingScene(scene);
  BundleAdjustmentOptions options = TestOptions();
  options.refine_focal_length = false;
  options.refine_extra_params = false;
  options.filter_max_reproj_error = 0.0;
  options.max_problem_observations = start.NumObservations() / 4;
  const size_t stride = (start.NumObservations() + options.max_problem_observations - 1) /
                        options.max_problem_observations;
  std::vector<point3D_t> point_ids;
  for (const auto& [point_id, point] : start.Points3D()) point_ids.push_back(point_id);
  std::sort(point_ids.begin(), point_ids.end());
  const image_t shifted_image = 1;
  for (size_t k = 0; k < point_ids.size(); k += stride) {
    for (const TrackElement& el : start.GetPoint3D(point_ids[k]).track) {
      if (el.image_id == shifted_image) {
        start.GetImage(el.image_id).points2D[el.point2D_idx].xy.x() += 15.0;
      }
    }
  }

  Reconstruction undone = start;
  const BundleAdjustmentSummary summary = RunBundleAdjustment(options, &undone);
  SCOPED_TRACE(summary.Report());
  EXPECT_TRUE(summary.split_undone);
  EXPECT_FALSE(summary.converged);
  EXPECT_GT(summary.final_cost, 1.01 * summary.initial_cost);
  EXPECT_NE(summary.Report().find("undone: the cost rose"), std::string::npos);
  for (const auto& [image_id, image] : undone.Images()) {
    const Rigid3d& before = start.GetImage(image_id).cam_from_world;
    EXPECT_EQ(image.cam_from_world.rotation.coeffs(), before.rotation.coeffs()) << image_id;
    EXPECT_EQ(image.cam_from_world.translation, before.translation) << image_id;
  }
  for (const auto& [point_id, point] : undone.Points3D()) {
    EXPECT_EQ(point.xyz, start.GetPoint3D(point_id).xyz) << point_id;
  }
  EXPECT_EQ(summary.final_mean_reproj_error, summary.initial_mean_reproj_error);

  // Allowed to rise, the split result is kept and the camera has moved.
  options.max_split_cost_increase = 1e9;
  Reconstruction kept = start;
  const BundleAdjustmentSummary kept_summary = RunBundleAdjustment(options, &kept);
  EXPECT_FALSE(kept_summary.split_undone);
  EXPECT_GT(kept_summary.final_cost, 1.01 * kept_summary.initial_cost);
  EXPECT_GT(kept.GetImage(shifted_image)
                .cam_from_world.rotation.angularDistance(
                    start.GetImage(shifted_image).cam_from_world.rotation),
            1e-3);
}

// Points-only problems are solved one point at a time, so the thread count
// cannot change the result (bit for bit), and points kept constant stay.
TEST(BundleAdjustment, PointsOnlySolvesDoNotDependOnTheThreadCount) {
  RingSceneOptions scene;
  scene.num_points = 800;
  const Reconstruction gt = MakeRingScene(scene);
  Reconstruction one = gt;
  Perturb(&one, 0.0, 0.0, 0.05, 23);
  Reconstruction two = one;
  BundleAdjustmentOptions options = TestOptions();
  options.refine_poses = false;
  options.refine_focal_length = false;
  options.refine_extra_params = false;
  options.max_problem_observations = 1;   // Every point on its own.
  options.filter_max_reproj_error = 0.0;  // Keep the perturbed constant point.
  const point3D_t kept = one.Points3D().begin()->first;
  options.constant_point_ids = {kept};
  options.num_threads = 1;
  const BundleAdjustmentSummary s1 = RunBundleAdjustment(options, &one);
  options.num_threads = 2;
  const BundleAdjustmentSummary s2 = RunBundleAdjustment(options, &two);
  SCOPED_TRACE(s2.Report());
  EXPECT_EQ(s1.num_point_problems, static_cast<int>(gt.Points3D().size()) - 1);
  EXPECT_EQ(s2.num_point_problems, s1.num_point_problems);
  EXPECT_TRUE(s2.converged);
  EXPECT_GT(s2.points_only_seconds, 0.0);
  for (const auto& [id, point] : two.Points3D()) {
    EXPECT_EQ(point.xyz, one.GetPoint3D(id).xyz);
    if (id != kept) {
      EXPECT_LT((point.xyz - gt.GetPoint3D(id).xyz).norm(), 1e-9);
    }
  }
  EXPECT_GT((two.GetPoint3D(kept).xyz - gt.GetPoint3D(kept).xyz).norm(), 1e-6);
}

TEST(BundleAdjustment, CauchyBeatsTrivialLossAndFilterRemovesExactlyTheOutliers) {
  RingSceneOptions scene;
  scene.num_points = 400;
  const Reconstruction gt = MakeRingScene(scene);
  Reconstruction corrupted = gt;
  // Corrupt ~5% of observations, at most one per point and only in tracks
  // of >= 4 so that no point loses its track when they are filtered.
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::set<std::pair<image_t, point2D_t>> outliers;
  const size_t target = gt.NumObservations() / 20;
  for (const auto& [id, point] : gt.Points3D()) {
    if (outliers.size() >= target) break;
    if (point.track.size() < 4 || uniform(rng) > 0.6) continue;
    const TrackElement el = point.track[static_cast<size_t>(uniform(rng) * point.track.size())];
    const double angle = 2.0 * M_PI * uniform(rng);
    const double magnitude = 15.0 + 25.0 * uniform(rng);
    corrupted.GetImage(el.image_id).points2D[el.point2D_idx].xy +=
        magnitude * Eigen::Vector2d(std::cos(angle), std::sin(angle));
    outliers.insert({el.image_id, el.point2D_idx});
  }
  ASSERT_EQ(outliers.size(), target);
  Perturb(&corrupted, 0.02, 0.03, 0.02, 13);

  BundleAdjustmentOptions options = TestOptions();
  options.refine_focal_length = false;
  options.refine_extra_params = false;
  options.filter_max_reproj_error = 0.0;
  Reconstruction trivial = corrupted;
  RunBundleAdjustment(options, &trivial);
  const AlignedErrors trivial_errors = CompareAligned(trivial, gt);

  options.loss = BundleAdjustmentOptions::Loss::kCauchy;
  options.filter_max_reproj_error = 3.0;
  Reconstruction cauchy = corrupted;
  const BundleAdjustmentSummary summary = RunBundleAdjustment(options, &cauchy);
  SCOPED_TRACE(summary.Report());
  const AlignedErrors cauchy_errors = CompareAligned(cauchy, gt);
  std::printf("max rotation/centre error: trivial %.3g rad / %.3g, cauchy %.3g rad / %.3g\n",
              trivial_errors.max_rotation_rad, trivial_errors.max_centre,
              cauchy_errors.max_rotation_rad, cauchy_errors.max_centre);
  EXPECT_LT(cauchy_errors.max_rotation_rad, 0.1 * trivial_errors.max_rotation_rad);
  EXPECT_LT(cauchy_errors.max_centre, 0.1 * trivial_errors.max_centre);
  EXPECT_LT(cauchy_errors.max_centre, 1e-3);

  EXPECT_EQ(summary.filter.num_observations_removed, outliers.size());
  EXPECT_EQ(summary.filter.num_points_removed, 0u);
  for (const auto& [id, image] : cauchy.Images()) {
    for (point2D_t idx = 0; idx < image.points2D.size(); ++idx) {
      EXPECT_EQ(image.points2D[idx].HasPoint3D(), outliers.count({id, idx}) == 0);
    }
  }
  EXPECT_LT(cauchy.ComputeMeanReprojectionError(), 0.05);
}

TEST(BundleAdjustment, FilterDropsLargeErrorsPointsBehindAndShortTracks) {
  Reconstruction rec = MakeRingScene({.num_images = 4, .num_points = 3});
  ASSERT_EQ(rec.Points3D().size(), 3u);
  std::vector<point3D_t> ids;
  for (const auto& [id, point] : rec.Points3D()) ids.push_back(id);
  // Point 0: one observation 3.5 px off (removed), one 2.5 px off (kept).
  const Point3D p0 = rec.GetPoint3D(ids[0]);
  ASSERT_GE(p0.track.size(), 3u);
  rec.GetImage(p0.track[0].image_id).points2D[p0.track[0].point2D_idx].xy.x() += 3.5;
  rec.GetImage(p0.track[1].image_id).points2D[p0.track[1].point2D_idx].xy.y() += 2.5;
  // Point 1: moved behind image 1's camera, whose observation then fails;
  // keep a 2-track by trimming it first.
  Point3D& p1 = rec.GetPoint3D(ids[1]);
  while (p1.track.size() > 2) {
    rec.DeleteObservation(p1.track.back().image_id, p1.track.back().point2D_idx, false);
  }
  const Image& behind = rec.GetImage(p1.track[0].image_id);
  const Eigen::Vector3d in_cam = behind.cam_from_world * p1.xyz;
  p1.xyz = behind.cam_from_world.Inverse() * Eigen::Vector3d(in_cam.x(), in_cam.y(), -in_cam.z());
  const size_t observations = rec.NumObservations();

  const FilterSummary summary = FilterObservations(&rec, 3.0, 2);
  // Point 1 loses at least its behind observation and, left short, is deleted.
  EXPECT_EQ(summary.num_points_removed, 1u);
  EXPECT_FALSE(rec.Points3D().contains(ids[1]));
  EXPECT_EQ(rec.GetPoint3D(ids[0]).track.size(), p0.track.size() - 1);
  EXPECT_EQ(rec.NumObservations(), observations - summary.num_observations_removed);
  EXPECT_EQ(summary.num_observations_removed, 1u + 2u);
  EXPECT_NO_THROW(rec.Validate("filtered"));
}

TEST(BundleAdjustment, SkipsObservationsBehindTheCameraAndFiltersThem) {
  const Reconstruction gt = MakeRingScene({});
  Reconstruction rec = gt;
  const point3D_t moved = rec.Points3D().begin()->first;
  Point3D& point = rec.GetPoint3D(moved);
  const Image& image = rec.GetImage(point.track[0].image_id);
  const Eigen::Vector3d in_cam = image.cam_from_world * point.xyz;
  point.xyz = image.cam_from_world.Inverse() * Eigen::Vector3d(in_cam.x(), in_cam.y(), -in_cam.z());
  BundleAdjustmentOptions options = TestOptions();
  options.refine_poses = false;
  const BundleAdjustmentSummary summary = RunBundleAdjustment(options, &rec);
  SCOPED_TRACE(summary.Report());
  EXPECT_GE(summary.num_skipped_behind, 1u);
  EXPECT_TRUE(std::isfinite(summary.final_cost));
  EXPECT_LT(summary.num_skipped_behind, point.track.size() - 1);
  // The views in front pull the point back to the truth, so the skipped
  // observations fit again and nothing is filtered.
  EXPECT_LT((rec.GetPoint3D(moved).xyz - gt.GetPoint3D(moved).xyz).norm(), 1e-8);
  EXPECT_EQ(summary.filter.num_observations_removed, 0u);
  EXPECT_NO_THROW(rec.Validate("ba result"));
}

TEST(BundleAdjustment, InvalidOptionsThrow) {
  BundleAdjustmentOptions options;
  options.loss_scale = 0.0;
  EXPECT_THROW(options.Check(), Error);
  options = {};
  options.num_threads = 0;
  Reconstruction rec;
  EXPECT_THROW(RunBundleAdjustment(options, &rec), Error);
}

// Timing only: 20 images x 20k points on 2 threads. Run with
// --gtest_also_run_disabled_tests.
TEST(BundleAdjustment, DISABLED_Timing20Images20kPoints) {
  RingSceneOptions scene;
  scene.num_images = 20;
  scene.num_points = 20000;
  const Reconstruction gt = MakeRingScene(scene);
  Reconstruction rec = gt;
  Perturb(&rec, 0.02, 0.03, 0.02, 17);
  BundleAdjustmentOptions options;
  const char* threads = std::getenv("DENSESFM_BA_THREADS");
  options.num_threads = threads != nullptr ? std::atoi(threads) : 2;
  options.print_progress = std::getenv("DENSESFM_BA_PROGRESS") != nullptr;
  const BundleAdjustmentSummary summary = RunBundleAdjustment(options, &rec);
  std::printf("%s\ntotal %.3f s\n", summary.Report().c_str(), summary.total_seconds);
  EXPECT_LT(summary.final_mean_reproj_error, 1e-3);
}

}  // namespace
}  // namespace densesfm
