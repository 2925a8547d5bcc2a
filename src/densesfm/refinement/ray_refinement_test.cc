#include "densesfm/refinement/ray_refinement.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <string_view>

#include "densesfm/refinement/refinement_test_util.h"
#include "densesfm/synth/synthetic_scene.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

using refinement_test::ImagesById;
using refinement_test::MakeGtTracks;
using refinement_test::Median;
using refinement_test::QueryErrors;
using refinement_test::SceneOptions;
using refinement_test::ShiftPointsAlongReferenceRays;

struct RayFixture {
  SyntheticScene scene;
  std::vector<cv::Mat> images;
  ImageLoader loader;
  RayFixture() : scene(GenerateSyntheticScene(SceneOptions(6))), images(ImagesById(scene)) {
    loader = [this](image_t id) { return id < images.size() ? images[id] : cv::Mat(); };
  }
};

TEST(RayRefinement, FindsTheSurfaceAlongTheReferenceRay) {
  RayFixture f;
  Reconstruction model = MakeGtTracks(f.scene, 1500, 3, 6, 13);
  ASSERT_LT(Median(QueryErrors(f.scene, model)), 1e-6);
  ShiftPointsAlongReferenceRays(0.04, 3, &model);
  const double before = Median(QueryErrors(f.scene, model));
  RayRefinementOptions options;
  options.delete_inconsistent = options.delete_flat = false;
  // Each view measured on its own: less precise than the projections below,
  // but well within a pixel.
  Reconstruction measured = model;
  RefineTracksAlongRays(options, f.loader, &measured);
  const double measured_median = Median(QueryErrors(f.scene, measured));
  std::printf("ray refinement, views measured: median query error %.3f px\n", measured_median);
  EXPECT_LT(measured_median, 0.15);
  options.project_keypoints = true;
  const RayRefinementStats stats = RefineTracksAlongRays(options, f.loader, &model);
  const std::vector<double> after = QueryErrors(f.scene, model);
  std::printf("ray refinement: median query error %.3f -> %.3f px; %s\n", before, Median(after),
              stats.Report().c_str());
  EXPECT_GT(before, 0.4);
  EXPECT_LT(Median(after), 0.1);
  EXPECT_EQ(stats.num_tracks, model.Points3D().size());
  EXPECT_GT(stats.num_refined, stats.num_tracks * 8 / 10);
  EXPECT_EQ(stats.num_deleted, 0u);
  // Every refined track is consistent: its keypoints are its projections.
  for (const auto& [point_id, point] : model.Points3D()) {
    for (const TrackElement& element : point.track) {
      const Image& image = model.GetImage(element.image_id);
      Eigen::Vector2d xy;
      ASSERT_TRUE(model.CameraOf(image).ProjectPoint(image.cam_from_world * point.xyz, &xy));
      if (stats.num_views_kept == 0 && stats.num_refined == stats.num_tracks) {
        EXPECT_LT((xy - image.points2D[element.point2D_idx].xy).norm(), 1e-6);
      }
    }
  }
}

// Without measurement (or with a gain no correlation can reach, or a dead
// zone wider than the measured range) the refinement moves the points and
// leaves every keypoint where it was.
TEST(RayRefinement, KeypointsCanStayWhereTheyWere) {
  RayFixture f;
  Reconstruction model = MakeGtTracks(f.scene, 400, 3, 6, 13);
  ShiftPointsAlongReferenceRays(0.04, 3, &model);
  RayRefinementOptions options;
  options.delete_inconsistent = options.delete_flat = false;
  const auto keypoints_moved = [&](const Reconstruction& refined) {
    size_t moved = 0;
    for (const auto& [id, image] : refined.Images()) {
      for (size_t k = 0; k < image.points2D.size(); ++k) {
        moved += (image.points2D[k].xy - model.GetImage(id).points2D[k].xy).norm() > 0.0 ? 1 : 0;
      }
    }
    return moved;
  };
  Reconstruction measured = model;
  RefineTracksAlongRays(options, f.loader, &measured);
  EXPECT_GT(keypoints_moved(measured), 100u);
  for (const std::string_view rule : {"no measurement", "gain", "dead zone", "no blend"}) {
    RayRefinementOptions kept = options;
    if (rule == "gain") {
      kept.min_measure_gain = 2.5;  // ZNCC differences are at most 2.
    } else if (rule == "dead zone") {
      kept.min_measure_move_px = 100.0;
    } else if (rule == "no blend") {
      kept.measure_blend = 0.0;
    } else {
      kept.measure_keypoints = false;
    }
    Reconstruction refined = model;
    const RayRefinementStats stats = RefineTracksAlongRays(kept, f.loader, &refined);
    EXPECT_GT(stats.num_refined, stats.num_tracks * 8 / 10);
    EXPECT_EQ(stats.num_observations_moved, 0u);
    EXPECT_EQ(keypoints_moved(refined), 0u) << rule;
  }
  // A blend of one half moves each keypoint halfway to its measured position.
  RayRefinementOptions half = options;
  half.measure_blend = 0.5;
  Reconstruction halfway = model;
  RefineTracksAlongRays(half, f.loader, &halfway);
  for (const auto& [id, image] : halfway.Images()) {
    for (size_t k = 0; k < image.points2D.size(); ++k) {
      const Eigen::Vector2d& before = model.GetImage(id).points2D[k].xy;
      const Eigen::Vector2d& full = measured.GetImage(id).points2D[k].xy;
      EXPECT_LT((image.points2D[k].xy - 0.5 * (before + full)).norm(), 1e-9);
    }
  }
}

// A point moved far beyond the searched range finds no depth that
// correlates and is deleted; with deletion off it stays as it was.
TEST(RayRefinement, DeletesTracksThatCorrelateNowhereInRange) {
  RayFixture f;
  Reconstruction model = MakeGtTracks(f.scene, 300, 3, 6, 17);
  ShiftPointsAlongReferenceRays(0.0, 1, &model);
  Reconstruction far = model;
  for (const point3D_t id : far.Points3D().InsertionOrder()) {
    Point3D& point = far.GetPoint3D(id);
    const TrackElement& reference = point.track[SelectReferenceElement(far, point)];
    const Eigen::Vector3d centre = far.GetImage(reference.image_id).ProjectionCenter();
    point.xyz = centre + 1.3 * (point.xyz - centre);  // Tens of pixels off in the queries.
  }
  RayRefinementOptions options;
  Reconstruction kept = far;
  const RayRefinementStats deleted = RefineTracksAlongRays(options, f.loader, &far);
  EXPECT_GT(deleted.num_deleted, deleted.num_tracks * 9 / 10);
  EXPECT_EQ(far.Points3D().size(), deleted.num_tracks - deleted.num_deleted);
  options.delete_inconsistent = options.delete_flat = false;
  const size_t before = kept.Points3D().size();
  const RayRefinementStats untouched = RefineTracksAlongRays(options, f.loader, &kept);
  EXPECT_EQ(untouched.num_deleted, 0u);
  EXPECT_EQ(kept.Points3D().size(), before);
}

// The surface painted with stripes that are vertical and 4 px apart in the
// first view: along the (horizontal) epipolar line of a two-view track the
// patch correlates equally well every period, so no depth is better than the
// next. (More views at other baselines would tell the periods apart.)
std::vector<cv::Mat> StripedViews(const SyntheticScene& scene) {
  const Reconstruction& model = scene.model();
  const Image& first = model.GetImage(scene.views().front().image_id);
  std::vector<cv::Mat> images;
  for (const SyntheticView& view : scene.views()) {
    const Image& image = model.GetImage(view.image_id);
    const Camera& camera = model.CameraOf(image);
    const Rigid3d world_from_cam = image.cam_from_world.Inverse();
    cv::Mat striped(view.depth.size(), CV_8UC1, cv::Scalar(128));
    for (int y = 0; y < striped.rows; ++y) {
      for (int x = 0; x < striped.cols; ++x) {
        const float depth = view.depth.at<float>(y, x);
        if (!(depth > 0.0f)) continue;
        const Eigen::Vector2d uv = camera.CamFromImg(Eigen::Vector2d(x + 0.5, y + 0.5));
        const Eigen::Vector3d world =
            world_from_cam * (depth * Eigen::Vector3d(uv.x(), uv.y(), 1.0));
        Eigen::Vector2d in_first;
        if (!model.CameraOf(first).ProjectPoint(first.cam_from_world * world, &in_first)) continue;
        striped.at<uint8_t>(y, x) =
            cv::saturate_cast<uint8_t>(128.0 + 100.0 * std::sin(2.0 * M_PI * in_first.x() / 4.0));
      }
    }
    if (images.size() <= view.image_id) images.resize(view.image_id + 1);
    images[view.image_id] = striped;
  }
  return images;
}

TEST(RayRefinement, RepeatedTextureAlongTheRayIsAmbiguous) {
  RayFixture f;
  Reconstruction model = MakeGtTracks(f.scene, 300, 2, 2, 19);
  const std::vector<cv::Mat> stripes = StripedViews(f.scene);
  const ImageLoader loader = [&stripes](image_t id) {
    return id < stripes.size() ? stripes[id] : cv::Mat();
  };
  RayRefinementOptions options;
  options.delete_inconsistent = options.delete_flat = false;
  options.search_range_px = 6.0;  // Rivals one period off lie inside the range.
  Reconstruction guarded = model;
  const RayRefinementStats with_test = RefineTracksAlongRays(options, loader, &guarded);
  std::printf("stripes, rival peaks tested: %s\n", with_test.Report().c_str());
  EXPECT_GT(with_test.num_ambiguous, with_test.num_tracks / 2);
  options.min_peak_margin = 0.0;
  const RayRefinementStats without = RefineTracksAlongRays(options, loader, &model);
  std::printf("stripes, untested: %s\n", without.Report().c_str());
  EXPECT_EQ(without.num_ambiguous, 0u);
  // The tracks start on the surface: every move is an error, here to the
  // next period.
  EXPECT_GT(without.mean_movement_px, 1.0);
  EXPECT_GT(without.num_refined, with_test.num_refined + with_test.num_tracks / 2);
}

TEST(RayRefinement, ChecksItsOptions) {
  RayRefinementOptions options;
  options.Check();
  options.patch_radius = 0;
  EXPECT_THROW(options.Check(), Error);
  options = {};
  options.coarse_step_px = 10.0;  // Beyond the range.
  EXPECT_THROW(options.Check(), Error);
  options = {};
  options.num_normal_neighbours = 2;
  EXPECT_THROW(options.Check(), Error);
  options = {};
  options.min_peak_margin = -0.1;
  EXPECT_THROW(options.Check(), Error);
}

}  // namespace
}  // namespace densesfm
