#include "densesfm/sfm/triangulation.h"

#include <cmath>
#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "densesfm/testing/testing.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

// Cameras on an arc of `arc` radians at radius 6 around the origin.
Reconstruction MakeCameras(int num_images, double arc, CameraModelId model, double k1) {
  Reconstruction rec;
  Camera camera = Camera::Create(1, model, 600.0, 800, 600);
  if (!camera.ExtraParamsIdxs().empty()) camera.params[camera.ExtraParamsIdxs()[0]] = k1;
  rec.AddCamera(camera);
  for (int i = 0; i < num_images; ++i) {
    const double angle = arc * (i - 0.5 * (num_images - 1)) / std::max(1, num_images - 1);
    Image image;
    image.image_id = static_cast<image_t>(i + 1);
    image.name = "img" + std::to_string(i);
    image.camera_id = 1;
    image.cam_from_world =
        LookAt(Eigen::Vector3d(6.0 * std::sin(angle), -6.0 * std::cos(angle), 0.3 * i),
               Eigen::Vector3d::Zero());
    rec.AddImage(image);
  }
  return rec;
}

Track Observe(const Reconstruction& rec, const Eigen::Vector3d& xyz) {
  Track track;
  for (const auto& [id, image] : rec.Images()) {
    const Eigen::Vector3d in_cam = image.cam_from_world * xyz;
    const Eigen::Vector2d xy = rec.CameraOf(image).ImgFromCam(in_cam.hnormalized());
    track.push_back({id, 0, xy});
  }
  return track;
}

std::vector<Eigen::Vector3d> RandomPoints(int n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(-1.5, 1.5);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < n; ++i) points.emplace_back(uniform(rng), uniform(rng), uniform(rng));
  return points;
}

TEST(Triangulation, ExactObservationsGiveTheTruePointsWithDistortion) {
  for (const bool refine : {false, true}) {
    Reconstruction rec = MakeCameras(6, 1.2, CameraModelId::kSimpleRadial, -0.05);
    const std::vector<Eigen::Vector3d> points = RandomPoints(200, 3);
    std::vector<Track> tracks;
    for (const Eigen::Vector3d& xyz : points) tracks.push_back(Observe(rec, xyz));
    TriangulationOptions options;
    options.refine = refine;
    const TriangulationSummary summary = TriangulateTracks(options, tracks, &rec);
    ASSERT_EQ(summary.num_points, points.size());
    EXPECT_EQ(summary.num_observations, 6 * points.size());
    EXPECT_EQ(summary.num_outlier_observations, 0u);
    size_t i = 0;
    for (const auto& [id, point] : rec.Points3D()) {
      EXPECT_LT((point.xyz - points[i]).norm(), 1e-9) << "refine " << refine;
      EXPECT_EQ(point.track.size(), 6u);
      ++i;
    }
    EXPECT_LT(rec.ComputeMeanReprojectionError(), 1e-7);
    EXPECT_EQ(rec.GetImage(3).points2D.size(), points.size());
    EXPECT_NO_THROW(rec.Validate("triangulated"));
  }
}

TEST(Triangulation, DropsAGrossOutlierFromALongTrack) {
  Reconstruction rec = MakeCameras(8, 1.2, CameraModelId::kPinhole, 0.0);
  const std::vector<Eigen::Vector3d> points = RandomPoints(50, 4);
  std::vector<Track> tracks;
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0.0, 0.3);
  for (const Eigen::Vector3d& xyz : points) {
    Track track = Observe(rec, xyz);
    for (TrackObservation& obs : track) obs.xy += Eigen::Vector2d(noise(rng), noise(rng));
    track[tracks.size() % track.size()].xy += Eigen::Vector2d(25.0, -20.0);
    tracks.push_back(track);
  }
  // Reference: the same tracks without their outlier.
  std::vector<Track> clean = tracks;
  for (size_t i = 0; i < clean.size(); ++i)
    clean[i].erase(clean[i].begin() + static_cast<long>(i % 8));
  Reconstruction reference = rec;
  ASSERT_EQ(TriangulateTracks({}, clean, &reference).num_points, points.size());
  // Long tracks go through the sampled-pair path, too.
  for (const int exhaustive : {12, 4}) {
    Reconstruction model = rec;
    TriangulationOptions options;
    options.max_exhaustive_track_length = exhaustive;
    const TriangulationSummary summary = TriangulateTracks(options, tracks, &model);
    EXPECT_EQ(summary.num_points, points.size());
    EXPECT_EQ(summary.num_outlier_observations, points.size());
    size_t i = 0;
    for (const auto& [id, point] : model.Points3D()) {
      EXPECT_EQ(point.track.size(), 7u);
      for (const TrackElement& el : point.track) {
        EXPECT_NE(el.image_id, tracks[i][i % 8].image_id);
      }
      // The outlier has no influence: same point as without it.
      EXPECT_LT((point.xyz - reference.GetPoint3D(id).xyz).norm(), 1e-9);
      EXPECT_LT((point.xyz - points[i]).norm(), 0.05);
      EXPECT_LT(point.error, 1.0);
      ++i;
    }
  }
}

TEST(Triangulation, CheiralityAndAngleGates) {
  // Two cameras looking along +z, 1 m apart.
  Reconstruction rec;
  rec.AddCamera(Camera::Create(1, CameraModelId::kPinhole, 500.0, 640, 480));
  for (image_t id : {1u, 2u}) {
    Image image;
    image.image_id = id;
    image.name = std::to_string(id);
    image.camera_id = 1;
    image.cam_from_world.translation = Eigen::Vector3d(id == 1 ? 0.0 : -1.0, 0.0, 0.0);
    rec.AddImage(image);
  }
  const Camera& camera = rec.GetCamera(1);
  const auto project = [&](const Eigen::Vector3d& xyz) {
    Track track;
    for (const auto& [id, image] : rec.Images()) {
      const Eigen::Vector3d p = image.cam_from_world * xyz;
      track.push_back({id, 0, camera.ImgFromCam(Eigen::Vector2d(p.x() / p.z(), p.y() / p.z()))});
    }
    return track;
  };
  // Behind both cameras: the image coordinates are consistent, but the
  // triangulated point has negative depth.
  const Track behind = project(Eigen::Vector3d(0.5, 0.2, -5.0));
  // In front at 100 m: the ray angle is ~0.57 degrees.
  const Track far = project(Eigen::Vector3d(0.5, 0.2, 100.0));
  const Track near = project(Eigen::Vector3d(0.5, 0.2, 5.0));

  TriangulationOptions options;
  Reconstruction model = rec;
  const TriangulationSummary summary = TriangulateTracks(options, {behind, far, near}, &model);
  EXPECT_EQ(summary.num_rejected_cheirality, 1u);
  EXPECT_EQ(summary.num_rejected_angle, 1u);
  EXPECT_EQ(summary.num_points, 1u);
  EXPECT_LT((model.Points3D().begin()->second.xyz - Eigen::Vector3d(0.5, 0.2, 5.0)).norm(), 1e-9);

  // Relaxing the angle (as for forward motion) accepts the far point.
  options.min_tri_angle_deg = 0.5;
  model = rec;
  const TriangulationSummary relaxed = TriangulateTracks(options, {behind, far}, &model);
  EXPECT_EQ(relaxed.num_rejected_cheirality, 1u);
  EXPECT_EQ(relaxed.num_points, 1u);
  EXPECT_LT((model.Points3D().begin()->second.xyz - Eigen::Vector3d(0.5, 0.2, 100.0)).norm(), 1e-6);
}

TEST(Triangulation, ReprojectionGateAndUnknownImages) {
  Reconstruction rec = MakeCameras(2, 0.6, CameraModelId::kPinhole, 0.0);
  Track track = Observe(rec, Eigen::Vector3d(0.1, 0.2, 0.3));
  track[1].xy.y() += 30.0;  // Off the epipolar line: no point explains both.
  Track unknown = Observe(rec, Eigen::Vector3d(0.1, 0.2, 0.3));
  unknown[1].image_id = 42;
  const TriangulationSummary summary = TriangulateTracks({}, {track, unknown}, &rec);
  EXPECT_EQ(summary.num_rejected_error, 1u);
  EXPECT_EQ(summary.num_rejected_short, 1u);
  EXPECT_EQ(summary.num_skipped_observations, 1u);
  EXPECT_TRUE(rec.Points3D().empty());
  EXPECT_TRUE(rec.GetImage(1).points2D.empty());
}

TEST(Triangulation, ColoursAndTracksFromMatches) {
  Reconstruction rec = MakeCameras(3, 0.8, CameraModelId::kPinhole, 0.0);
  const std::vector<Eigen::Vector3d> points = RandomPoints(20, 8);
  // Pairwise coordinate matches -> tracks -> points.
  std::vector<ImagePairCoordinateMatches> pairs;
  for (image_t a = 1; a <= 3; ++a) {
    for (image_t b = a + 1; b <= 3; ++b) {
      ImagePairCoordinateMatches pair{a, b, {}};
      for (const Eigen::Vector3d& xyz : points) {
        const Track t = Observe(rec, xyz);
        pair.matches.push_back({t[a - 1].xy, t[b - 1].xy});
      }
      pairs.push_back(pair);
    }
  }
  const TrackBuilderResult tracks = BuildTracksFromCoordinates({}, pairs);
  ASSERT_EQ(tracks.tracks.size(), points.size());
  const TriangulationSummary summary = TriangulateTracks(
      {}, tracks.tracks, &rec,
      [](image_t id, const Eigen::Vector2d&) { return Vector3ub(static_cast<uint8_t>(id), 2, 3); });
  EXPECT_EQ(summary.num_points, points.size());
  for (const auto& [id, point] : rec.Points3D()) {
    EXPECT_EQ(point.color, Vector3ub(1, 2, 3));
    double best = 1e9;
    for (const Eigen::Vector3d& xyz : points) best = std::min(best, (xyz - point.xyz).norm());
    EXPECT_LT(best, 1e-9);
  }
  EXPECT_NO_THROW(rec.Validate("triangulated"));

  Track twice = tracks.tracks[0];
  twice[1].image_id = twice[0].image_id;
  EXPECT_THROW(TriangulateTracks({}, {twice}, &rec), Error);
}

}  // namespace
}  // namespace densesfm
