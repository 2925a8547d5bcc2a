#include "densesfm/refinement/track_shards.h"

#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "densesfm/refinement/refinement_test_util.h"
#include "densesfm/refinement/sharded_refinement.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

struct TrackShardFixture {
  SyntheticScene scene = GenerateSyntheticScene(refinement_test::SceneOptions());
  std::vector<cv::Mat> images = refinement_test::ImagesById(scene);
  Reconstruction model;
  ImageLoader loader = [this](image_t id) { return images[id]; };

  TrackShardFixture() {
    model = refinement_test::MakeGtTracks(scene, 60, 2, 6, 3);
    refinement_test::PerturbKeypoints(1.0, 5, &model);
  }
};

const TrackShardFixture& TrackShardScene() {
  static const TrackShardFixture scene;
  return scene;
}

void ExpectSameKeypoints(const Reconstruction& a, const Reconstruction& b) {
  for (const auto& [id, image] : a.Images()) {
    const Image& other = b.GetImage(id);
    ASSERT_EQ(image.points2D.size(), other.points2D.size());
    for (size_t k = 0; k < image.points2D.size(); ++k) {
      EXPECT_EQ(image.points2D[k].xy, other.points2D[k].xy) << "image " << id << " keypoint " << k;
    }
  }
}

TEST(TrackShards, ChunksOfAllShardsGiveTheUnshardedKeypoints) {
  const TrackShardFixture& s = TrackShardScene();
  TrackRefinementOptions options;
  Reconstruction whole = s.model;
  const TrackRefinementStats expected = RefineTracks(options, s.loader, &whole);
  ASSERT_GT(expected.num_observations_moved, 20u);

  const auto dir = testing::MakeScratchDir();
  std::vector<RefinedTrackChunk> chunks;
  for (int i = 0; i < 3; ++i) {
    const auto path = dir / fmt::format("shard-{}.dsfm-tracks", i);
    WriteRefinedTrackChunk(path, MatchTrackShard(options, s.loader, s.model, Shard{i, 3}));
    chunks.push_back(ReadRefinedTrackChunk(path));
    EXPECT_EQ(chunks.back().shard.index, i);
  }
  // Any order of the chunks.
  std::swap(chunks[0], chunks[2]);
  Reconstruction merged = s.model;
  const TrackRefinementStats stats = ApplyRefinedTrackChunks(chunks, &merged);
  ExpectSameKeypoints(whole, merged);
  EXPECT_EQ(stats.num_tracks, expected.num_tracks);
  EXPECT_EQ(stats.num_tracks_refined, expected.num_tracks_refined);
  EXPECT_EQ(stats.num_observations_moved, expected.num_observations_moved);
  EXPECT_EQ(stats.num_rejected_far, expected.num_rejected_far);
  EXPECT_EQ(stats.num_rejected_inconsistent, expected.num_rejected_inconsistent);
  EXPECT_NEAR(stats.mean_movement_px, expected.mean_movement_px, 1e-12);
  EXPECT_NEAR(stats.mean_confidence, expected.mean_confidence, 1e-12);
}

void ExpectShardError(const std::function<void()>& run, const std::string& part) {
  try {
    run();
    ADD_FAILURE() << "no error with '" << part << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
  }
}

TEST(TrackShards, IncompleteMixedForeignOrCorruptChunksAreRefused) {
  const TrackShardFixture& s = TrackShardScene();
  TrackRefinementOptions options;
  const RefinedTrackChunk a = MatchTrackShard(options, s.loader, s.model, Shard{0, 2});
  const RefinedTrackChunk b = MatchTrackShard(options, s.loader, s.model, Shard{1, 2});
  Reconstruction model = s.model;
  ExpectShardError([&] { ApplyRefinedTrackChunks({a}, &model); }, "shard 1/2 is missing");
  ExpectShardError([&] { ApplyRefinedTrackChunks({a, a}, &model); }, "shard 0/2 given twice");
  RefinedTrackChunk third = b;
  third.shard = {1, 3};
  ExpectShardError([&] { ApplyRefinedTrackChunks({a, third}, &model); }, "chunks of 2 and of 3");
  Reconstruction moved = s.model;
  moved.GetImage(moved.Images().begin()->first).cam_from_world.translation.x() += 1e-9;
  ExpectShardError([&] { ApplyRefinedTrackChunks({a, b}, &moved); }, "matched on another model");

  const auto path = testing::MakeScratchDir() / "a.dsfm-tracks";
  WriteRefinedTrackChunk(path, a);
  std::string bytes = ReadFileToString(path);
  bytes[bytes.size() / 2] ^= 1;
  WriteFileAtomically(path, bytes);
  ExpectShardError([&] { ReadRefinedTrackChunk(path); },
                   "a.dsfm-tracks: corrupt refined-track chunk");
  WriteFileAtomically(path, "nonsense");
  ExpectShardError([&] { ReadRefinedTrackChunk(path); }, "not a densesfm refined-track chunk");
}

// Every point, track and keypoint of two models, exactly.
void ExpectSameModel(const Reconstruction& a, const Reconstruction& b) {
  ExpectSameKeypoints(a, b);
  ASSERT_EQ(a.Points3D().InsertionOrder(), b.Points3D().InsertionOrder());
  for (const auto& [id, point] : a.Points3D()) {
    const Point3D& other = b.GetPoint3D(id);
    EXPECT_EQ(point.xyz, other.xyz) << "point " << id;
    ASSERT_EQ(point.track.size(), other.track.size()) << "point " << id;
    for (size_t k = 0; k < point.track.size(); ++k) {
      EXPECT_EQ(point.track[k].image_id, other.track[k].image_id);
      EXPECT_EQ(point.track[k].point2D_idx, other.track[k].point2D_idx);
    }
  }
}

// Tracks along their reference rays, a third of them moved far enough to be
// deleted: refined in three shards, the model changes exactly as in one call.
TEST(TrackShards, RayChunksOfAllShardsGiveTheUnshardedModel) {
  const TrackShardFixture& s = TrackShardScene();
  Reconstruction model = refinement_test::MakeGtTracks(s.scene, 240, 2, 6, 11);
  refinement_test::ShiftPointsAlongReferenceRays(0.03, 4, &model);
  const std::vector<point3D_t> ids = model.Points3D().InsertionOrder();
  for (size_t k = 0; k < ids.size(); k += 3) {
    Point3D& point = model.GetPoint3D(ids[k]);
    const TrackElement& reference = point.track[SelectReferenceElement(model, point)];
    const Eigen::Vector3d centre = model.GetImage(reference.image_id).ProjectionCenter();
    point.xyz = centre + 1.3 * (point.xyz - centre);
  }
  RayRefinementOptions options;
  Reconstruction whole = model;
  const RayRefinementStats expected = RefineTracksAlongRays(options, s.loader, &whole);
  ASSERT_GT(expected.num_refined, 60u);
  ASSERT_GT(expected.num_deleted, 40u);

  const auto dir = testing::MakeScratchDir();
  std::vector<RayTrackChunk> chunks;
  for (int i = 0; i < 3; ++i) {
    const auto path = dir / fmt::format("shard-{}.dsfm-rays", i);
    WriteRayTrackChunk(path, RefineRayTrackShard(options, s.loader, model, Shard{i, 3}));
    chunks.push_back(ReadRayTrackChunk(path));
  }
  std::swap(chunks[0], chunks[1]);
  Reconstruction merged = model;
  const RayRefinementStats stats = ApplyRayTrackChunks(options, chunks, &merged);
  ExpectSameModel(whole, merged);
  EXPECT_EQ(stats.num_tracks, expected.num_tracks);
  EXPECT_EQ(stats.num_refined, expected.num_refined);
  EXPECT_EQ(stats.num_deleted, expected.num_deleted);
  EXPECT_EQ(stats.num_views_removed, expected.num_views_removed);
  EXPECT_EQ(stats.num_observations_moved, expected.num_observations_moved);
  EXPECT_NEAR(stats.mean_movement_px, expected.mean_movement_px, 1e-12);

  // Results of another model, or a chunk cut short, are refused.
  ExpectShardError([&] { ApplyRayTrackChunks(options, chunks, &whole); },
                   "matched on another model");
  Reconstruction fresh = model;
  ExpectShardError(
      [&] {
        ApplyRayTrackChunks(options, {chunks[0], chunks[2]}, &fresh);
      },
      "shard 0/3 is missing");
  const auto path = dir / "shard-0.dsfm-rays";
  std::string bytes = ReadFileToString(path);
  WriteFileAtomically(path, bytes.substr(0, bytes.size() / 2));
  ExpectShardError([&] { ReadRayTrackChunk(path); }, "shard-0.dsfm-rays: corrupt ray-refinement");
}

// One process keeping its refinement in chunks (for a resume after a kill):
// the same model as in one piece, and a lost chunk is all that runs again.
TEST(TrackShards, ResumableChunksGiveTheModelOfOnePiece) {
  const TrackShardFixture& s = TrackShardScene();
  const Reconstruction model = refinement_test::MakeGtTracks(s.scene, 240, 2, 6, 12);
  IterativeRefinementOptions options;
  options.num_iterations = 1;
  options.run_bundle_adjustment = false;
  Reconstruction whole = model;
  RunIterativeRefinement(options, s.loader, &whole);

  const auto dir = testing::MakeScratchDir() / "chunks";
  EXPECT_EQ(WriteResumableChunks(options, s.loader, model, dir, 1000), 0);
  EXPECT_FALSE(std::filesystem::exists(dir));
  ASSERT_EQ(WriteResumableChunks(options, s.loader, model, dir, 50), 5);
  const auto lost = dir / "shard-3-of-5.dsfm-rays";
  ASSERT_TRUE(std::filesystem::exists(lost));
  const auto kept_time = std::filesystem::last_write_time(dir / "shard-0-of-5.dsfm-rays");
  std::filesystem::remove(lost);
  ASSERT_EQ(WriteResumableChunks(options, s.loader, model, dir, 50), 5);
  EXPECT_TRUE(std::filesystem::exists(lost));
  EXPECT_EQ(std::filesystem::last_write_time(dir / "shard-0-of-5.dsfm-rays"), kept_time);

  int num_shards = 0;
  const TrackSteps steps = TrackStepsFromChunks(options, dir, s.loader, &num_shards);
  EXPECT_EQ(num_shards, 5);
  Reconstruction chunked = model;
  RunIterativeRefinement(options, s.loader, &chunked, {}, {}, steps);
  ExpectSameModel(whole, chunked);
}

}  // namespace
}  // namespace densesfm
