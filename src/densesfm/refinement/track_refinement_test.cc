#include "densesfm/refinement/track_refinement.h"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <map>
#include <tuple>

#include <gtest/gtest.h>

#include "densesfm/refinement/refinement_test_util.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

using refinement_test::ErrorsOf;
using refinement_test::Median;

struct Outcome {
  double median_before = 0.0;
  double median_after = 0.0;
  double median_top_half = 0.0;  // Queries with the higher confidences.
  double median_bottom_half = 0.0;
  double tracks_per_second = 0.0;
  TrackRefinementStats stats;
};

const SyntheticScene& Scene() {
  static const SyntheticScene scene = GenerateSyntheticScene(refinement_test::SceneOptions());
  return scene;
}

const FeatureMapSet& Maps(const FeatureMapOptions& options, const Reconstruction& model) {
  static std::map<std::tuple<int, bool, double, int>, FeatureMapSet> cache;
  const auto key = std::make_tuple(static_cast<int>(options.type), options.center_channels,
                                   options.base_sigma, options.max_image_size);
  auto it = cache.find(key);
  if (it == cache.end()) {
    const std::vector<cv::Mat> images = refinement_test::ImagesById(Scene());
    it = cache
             .emplace(key, ComputeFeatureMaps(
                               options, [&](image_t id) { return images[id]; }, model))
             .first;
  }
  return it->second;
}

Outcome RunOnGt(const TrackRefinementOptions& options, double noise, int num_tracks,
                unsigned seed = 1) {
  const Reconstruction gt = refinement_test::MakeGtTracks(Scene(), num_tracks, 3, 6, seed);
  Reconstruction model = gt;
  refinement_test::PerturbKeypoints(noise, seed + 100, &model);
  const Reconstruction perturbed = model;
  std::vector<ObservationRefinement> details;
  Outcome outcome;
  outcome.stats = RefineTracks(options, Maps(options.features, model), &model, {}, &details);
  outcome.tracks_per_second = outcome.stats.TracksPerSecond();
  const auto after = refinement_test::RelativeQueryErrors(Scene(), model, details);
  const auto before = refinement_test::RelativeQueryErrors(Scene(), perturbed, details);
  outcome.median_before = Median(ErrorsOf(before));
  outcome.median_after = Median(ErrorsOf(after));
  std::vector<refinement_test::QueryError> sorted = after;
  std::sort(sorted.begin(), sorted.end(),
            [](const auto& a, const auto& b) { return a.confidence > b.confidence; });
  const auto half = static_cast<std::ptrdiff_t>(sorted.size() / 2);
  outcome.median_top_half = Median(ErrorsOf({sorted.begin(), sorted.begin() + half}));
  outcome.median_bottom_half = Median(ErrorsOf({sorted.begin() + half, sorted.end()}));
  return outcome;
}

void Print(const char* label, const Outcome& o) {
  std::printf("%-40s before %.3f after %.3f | top-50%% %.3f bottom-50%% %.3f | %.0f tracks/s\n",
              label, o.median_before, o.median_after, o.median_top_half, o.median_bottom_half,
              o.tracks_per_second);
}

struct MatcherSetting {
  const char* label;
  int stride;
  int fine_window;
};
// The single-stage full-resolution GP, the coarse stage
// alone, and coarse-to-fine (the default).
constexpr MatcherSetting kSettings[] = {
    {"stride 1", 1, 0}, {"stride 2", 2, 0}, {"stride 2 + fine 7", 2, 7}};

// Measurement sweep, run by hand: --gtest_also_run_disabled_tests. Median
// query error (px) after refinement, 400 tracks, 1 / 2 px noise, stride 1:
// intensity_gradient 0.383 / 0.446, local_jet 0.282 / 0.329, daisy 0.246 / 0.281.
TEST(TrackRefinement, DISABLED_Sweep) {
  for (const FeatureMapType type :
       {FeatureMapType::kIntensityGradient, FeatureMapType::kLocalJet, FeatureMapType::kDaisy}) {
    for (const MatcherSetting& setting : kSettings) {
      for (const double noise : {1.0, 2.0}) {
        TrackRefinementOptions options;
        options.features.type = type;
        options.matcher.query_stride = setting.stride;
        options.matcher.fine_window = setting.fine_window;
        const Outcome o = RunOnGt(options, noise, 400);
        const std::string label =
            fmt::format("{} {} noise {}", FeatureMapTypeName(type), setting.label, noise);
        Print(label.c_str(), o);
      }
    }
  }
}

TEST(TrackRefinement, RefinesNoisyGtTracksToSubpixel) {
  TrackRefinementOptions options;
  const Outcome one = RunOnGt(options, 1.0, 150);
  Print("daisy, 1 px noise", one);
  EXPECT_GT(one.median_before, 1.4);  // Two noisy keypoints: about sqrt(2) * 1.18 px.
  EXPECT_LE(one.median_after, 0.3);
  const Outcome two = RunOnGt(options, 2.0, 150, 2);
  Print("daisy, 2 px noise", two);
  EXPECT_LE(two.median_after, 0.4);
  // Confidence ranks errors: the confident half is markedly better.
  EXPECT_LT(one.median_top_half, 0.75 * one.median_bottom_half);
  EXPECT_LT(two.median_top_half, 0.75 * two.median_bottom_half);
  EXPECT_EQ(one.stats.num_tracks, 150u);
  EXPECT_GT(one.stats.num_tracks_refined, 140u);
  EXPECT_GT(one.stats.mean_movement_px, 0.5);
  EXPECT_GT(one.stats.mean_confidence, 0.0);
  EXPECT_LE(one.stats.mean_confidence, 1.0);
}

// Maps at 0.6x: the matcher works in map pixels, the model keeps image
// pixels. Errors grow by about the scale (0.28 px at full size).
TEST(TrackRefinement, RefinesOnDownscaledMapsInImagePixels) {
  TrackRefinementOptions options;
  options.features.max_image_size = 192;  // The scene's images are 320 px wide.
  const Outcome o = RunOnGt(options, 1.0, 150);
  Print("daisy at 0.6x, 1 px noise", o);
  EXPECT_GT(o.median_before, 1.4);
  EXPECT_LE(o.median_after, 0.6);
  EXPECT_GT(o.stats.num_tracks_refined, 130u);
}

TEST(TrackRefinement, FineStageBeatsCoarseOnly) {
  TrackRefinementOptions options;
  options.matcher.fine_window = 0;
  const Outcome coarse = RunOnGt(options, 1.0, 150);
  Print("daisy stride 2 without fine stage", coarse);
  const Outcome fine = RunOnGt(TrackRefinementOptions{}, 1.0, 150);
  EXPECT_LE(coarse.median_after, 0.45);
  EXPECT_LT(fine.median_after, 0.9 * coarse.median_after);
}

TEST(TrackRefinement, WritesModelAndReportsProgress) {
  const Reconstruction gt = refinement_test::MakeGtTracks(Scene(), 40, 3, 5, 5);
  Reconstruction model = gt;
  refinement_test::PerturbKeypoints(1.0, 9, &model);
  const Reconstruction before = model;
  const std::vector<cv::Mat> images = refinement_test::ImagesById(Scene());
  TrackRefinementOptions options;
  size_t last_done = 0, last_total = 0;
  const TrackRefinementStats stats =
      RefineTracks(options, images, &model, [&](size_t done, size_t total) {
        last_done = done;
        last_total = total;
      });
  EXPECT_EQ(last_done, 40u);
  EXPECT_EQ(last_total, 40u);
  EXPECT_GT(stats.feature_seconds, 0.0);
  size_t moved = 0;
  for (const auto& [point_id, point] : model.Points3D()) {
    for (const TrackElement& element : point.track) {
      const Eigen::Vector2d a = before.GetImage(element.image_id).points2D[element.point2D_idx].xy;
      const Eigen::Vector2d b = model.GetImage(element.image_id).points2D[element.point2D_idx].xy;
      moved += (a != b) ? 1 : 0;
      EXPECT_LT((a - b).norm(), 7.0 + 3.0 * std::sqrt(2.0) + 1e-9);  // Window bounds.
    }
  }
  EXPECT_EQ(moved, stats.num_observations_moved);
  EXPECT_GT(moved, stats.num_observations / 2);
  EXPECT_EQ(model.NumObservations(), before.NumObservations());
}

// Keypoints below an image's bound keep their xy; the rest are refined as
// before (the same noisy tracks, one image's first half fixed, one image
// fixed entirely).
TEST(TrackRefinement, FixedKeypointsKeepTheirPosition) {
  const Reconstruction gt = refinement_test::MakeGtTracks(Scene(), 120, 3, 5, 7);
  Reconstruction model = gt;
  refinement_test::PerturbKeypoints(1.0, 11, &model);
  const Reconstruction before = model;
  TrackRefinementOptions options;
  std::vector<image_t> ids;
  for (const auto& [id, image] : model.Images()) ids.push_back(id);
  ASSERT_GE(ids.size(), 3u);
  const auto half = static_cast<point2D_t>(model.GetImage(ids[0]).points2D.size() / 2);
  options.fixed_keypoints_below[ids[0]] = half;
  options.fixed_keypoints_below[ids[1]] =
      static_cast<point2D_t>(model.GetImage(ids[1]).points2D.size());
  const TrackRefinementStats stats =
      RefineTracks(options, Maps(options.features, model), &model, {}, nullptr);
  size_t moved_free = 0, free = 0;
  for (const auto& [point_id, point] : model.Points3D()) {
    for (const TrackElement& element : point.track) {
      const Eigen::Vector2d a = before.GetImage(element.image_id).points2D[element.point2D_idx].xy;
      const Eigen::Vector2d b = model.GetImage(element.image_id).points2D[element.point2D_idx].xy;
      const bool fixed =
          (element.image_id == ids[0] && element.point2D_idx < half) || element.image_id == ids[1];
      if (fixed) {
        EXPECT_EQ(a, b) << "image " << element.image_id << " keypoint " << element.point2D_idx;
      } else {
        ++free;
        moved_free += (a != b) ? 1 : 0;
      }
    }
  }
  EXPECT_GT(moved_free, free / 2);
  EXPECT_EQ(moved_free, stats.num_observations_moved);
}

TEST(TrackRefinement, GatesKeepKeypointsWhenFeaturesDisagree) {
  // Exact tracks, but every view is described by another view's image, so
  // the features cannot agree: ungated moves land anywhere in the window;
  // the projection gate keeps every keypoint within its radius of the exact
  // projection, and the consistency gate undoes most moves.
  const Reconstruction gt = refinement_test::MakeGtTracks(Scene(), 60, 3, 5, 11);
  std::vector<cv::Mat> images = refinement_test::ImagesById(Scene());
  std::vector<cv::Mat> shuffled = images;
  std::vector<image_t> ids;
  for (image_t id = 0; id < images.size(); ++id) {
    if (!images[id].empty()) ids.push_back(id);
  }
  for (size_t i = 0; i < ids.size(); ++i) shuffled[ids[i]] = images[ids[(i + 1) % ids.size()]];
  const auto max_move = [&](double projection_gate, double consistency_gate,
                            TrackRefinementStats* stats) {
    TrackRefinementOptions options;
    options.max_distance_to_projection_px = projection_gate;
    options.max_track_inconsistency_px = consistency_gate;
    Reconstruction model = gt;
    *stats = RefineTracks(options, shuffled, &model);
    double worst = 0.0;
    for (const auto& [point_id, point] : model.Points3D()) {
      for (const TrackElement& e : point.track) {
        worst = std::max(worst, (model.GetImage(e.image_id).points2D[e.point2D_idx].xy -
                                 gt.GetImage(e.image_id).points2D[e.point2D_idx].xy)
                                    .norm());
      }
    }
    return worst;
  };
  TrackRefinementStats ungated, projection, consistency;
  EXPECT_GT(max_move(0.0, 0.0, &ungated), 3.0);
  EXPECT_EQ(ungated.num_rejected_far + ungated.num_rejected_inconsistent, 0u);
  EXPECT_LE(max_move(1.5, 0.0, &projection), 1.5 + 1e-9);
  EXPECT_GT(projection.num_rejected_far, projection.num_observations / 4);
  EXPECT_LT(projection.num_observations_moved, ungated.num_observations_moved);
  max_move(0.0, 1.5, &consistency);
  EXPECT_GT(consistency.num_rejected_inconsistent, ungated.num_observations_moved / 2);
  EXPECT_LT(consistency.num_observations_moved, ungated.num_observations_moved / 2);
}

TEST(TrackRefinement, Throughput) {
  // Tracks of length 5 on 2 threads with precomputed features. The CPU time
  // is printed too: on a shared machine the wall clock mostly measures load.
  const Reconstruction gt = refinement_test::MakeGtTracks(Scene(), 2000, 5, 5, 11);
  for (const MatcherSetting& setting : kSettings) {
    Reconstruction model = gt;
    refinement_test::PerturbKeypoints(1.0, 12, &model);
    TrackRefinementOptions options;
    options.num_threads = 2;
    options.matcher.query_stride = setting.stride;
    options.matcher.fine_window = setting.fine_window;
    const FeatureMapSet& maps = Maps(options.features, model);
    const std::clock_t cpu_start = std::clock();
    const TrackRefinementStats stats = RefineTracks(options, maps, &model);
    const double cpu_seconds = static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
    std::printf("%s: %zu tracks, %.0f tracks/s wall, %.0f tracks per CPU second\n", setting.label,
                stats.num_tracks, stats.TracksPerSecond(),
                static_cast<double>(stats.num_tracks) / cpu_seconds);
    EXPECT_EQ(stats.num_tracks, 2000u);
  }
}

TEST(TrackRefinement, SelectsMedianScaleReferenceAndBags) {
  Reconstruction model;
  model.AddCamera(Camera::Create(1, CameraModelId::kPinhole, 100.0, 64, 64));
  // Cameras on the z axis at distances 1..5 in shuffled order; the point is
  // the origin, so scale f / depth is largest for the nearest camera.
  const double distances[] = {3.0, 1.0, 5.0, 2.0, 4.0};
  std::vector<TrackElement> track;
  for (image_t id = 1; id <= 5; ++id) {
    Image image;
    image.image_id = id;
    image.name = fmt::format("{}.png", id);
    image.camera_id = 1;
    image.cam_from_world.translation = Eigen::Vector3d(0, 0, distances[id - 1]);
    Point2D point2D;
    point2D.xy = Eigen::Vector2d(32, 32);
    image.points2D.push_back(point2D);
    model.AddImage(image);
    track.push_back({id, 0});
  }
  const point3D_t point_id = model.AddPoint3D(Eigen::Vector3d::Zero(), track);
  const Point3D& point = model.GetPoint3D(point_id);
  const size_t reference = SelectReferenceElement(model, point);
  EXPECT_EQ(point.track[reference].image_id, 1u);  // Distance 3: the median.
  const auto bags = MakeTrackBags(model, point, reference, 3);
  ASSERT_EQ(bags.size(), 2u);
  ASSERT_EQ(bags[0].size(), 2u);
  ASSERT_EQ(bags[1].size(), 2u);
  // Closest scales first: distances 2 and 4 (|log| 0.405, 0.288 -> 4 then 2).
  EXPECT_EQ(point.track[bags[0][0]].image_id, 5u);
  EXPECT_EQ(point.track[bags[0][1]].image_id, 4u);
  EXPECT_THROW(MakeTrackBags(model, point, reference, 1), Error);
}

TEST(TrackRefinement, BadInputThrows) {
  Reconstruction model = refinement_test::MakeGtTracks(Scene(), 5, 3, 4, 3);
  TrackRefinementOptions options;
  EXPECT_THROW(RefineTracks(options, std::vector<cv::Mat>{}, &model), Error);
  std::vector<cv::Mat> small(10, cv::Mat(10, 10, CV_8UC3, cv::Scalar(0, 0, 0)));
  EXPECT_THROW(RefineTracks(options, small, &model), Error);
  EXPECT_THROW(RefineTracks(options, refinement_test::ImagesById(Scene()), nullptr), Error);
}

TEST(TrackRefinement, OptionsCheck) {
  TrackRefinementOptions options;
  EXPECT_NO_THROW(options.Check());
  options.max_bag_size = 1;
  EXPECT_THROW(options.Check(), Error);
  options = {};
  options.min_confidence = 1.5;
  EXPECT_THROW(options.Check(), Error);
  options = {};
  options.num_threads = 0;
  EXPECT_THROW(options.Check(), Error);
  options = {};
  options.matcher.search_window = 14;
  EXPECT_THROW(options.Check(), Error);
  options = {};
  options.features.base_sigma = 0.0;
  EXPECT_THROW(options.Check(), Error);
}

}  // namespace
}  // namespace densesfm
