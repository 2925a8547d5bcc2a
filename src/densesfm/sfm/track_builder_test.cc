#include "densesfm/sfm/track_builder.h"

#include <random>
#include <set>

#include <gtest/gtest.h>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

// Track as sorted (image, keypoint) pairs for comparison.
std::vector<std::pair<image_t, point2D_t>> Elements(const Track& track) {
  std::vector<std::pair<image_t, point2D_t>> out;
  for (const TrackObservation& obs : track) out.emplace_back(obs.image_id, obs.keypoint_idx);
  return out;
}

KeypointMap GridKeypoints(int num_images, int per_image) {
  KeypointMap keypoints;
  for (int i = 1; i <= num_images; ++i) {
    for (int k = 0; k < per_image; ++k) keypoints[i].emplace_back(10.0 * k + i, 5.0 * i);
  }
  return keypoints;
}

TEST(TrackBuilder, ChainsMatchesIntoTracks) {
  const KeypointMap keypoints = GridKeypoints(3, 3);
  const std::vector<ImagePairMatches> pairs = {
      {1, 2, {{0, 1}, {2, 2}}},
      {2, 3, {{1, 0}}},
  };
  const TrackBuilderResult result = BuildTracks({}, keypoints, pairs);
  ASSERT_EQ(result.tracks.size(), 2u);
  EXPECT_EQ(Elements(result.tracks[0]),
            (std::vector<std::pair<image_t, point2D_t>>{{1, 0}, {2, 1}, {3, 0}}));
  EXPECT_EQ(Elements(result.tracks[1]),
            (std::vector<std::pair<image_t, point2D_t>>{{1, 2}, {2, 2}}));
  EXPECT_EQ(result.tracks[0][2].xy, keypoints.at(3)[0]);
  EXPECT_EQ(result.num_matches, 3u);
  EXPECT_EQ(result.num_components, 2u);
  EXPECT_EQ(result.num_conflicting_components, 0u);

  TrackBuilderOptions options;
  options.min_track_length = 3;
  const TrackBuilderResult long_only = BuildTracks(options, keypoints, pairs);
  ASSERT_EQ(long_only.tracks.size(), 1u);
  EXPECT_EQ(long_only.num_dropped_observations, 2u);
}

TEST(TrackBuilder, SplitsConflictKeepingTheStrongestMatches) {
  const KeypointMap keypoints = GridKeypoints(3, 2);
  // A0-B0 and B0-C0 matched in both directions; a single C0-A1 match would
  // put two keypoints of image 1 into one track.
  const std::vector<ImagePairMatches> pairs = {
      {1, 2, {{0, 0}}}, {2, 1, {{0, 0}}}, {2, 3, {{0, 0}}}, {3, 2, {{0, 0}}}, {3, 1, {{0, 1}}},
  };
  const TrackBuilderResult result = BuildTracks({}, keypoints, pairs);
  ASSERT_EQ(result.tracks.size(), 1u);
  EXPECT_EQ(Elements(result.tracks[0]),
            (std::vector<std::pair<image_t, point2D_t>>{{1, 0}, {2, 0}, {3, 0}}));
  EXPECT_EQ(result.num_conflicting_components, 1u);
  EXPECT_EQ(result.num_tracks_from_splits, 1u);
  EXPECT_EQ(result.num_dropped_observations, 1u);  // A1 is left alone.
}

TEST(TrackBuilder, WrongMatchBetweenTwoTracksSplitsThemBack) {
  const KeypointMap keypoints = GridKeypoints(4, 2);
  std::vector<ImagePairMatches> pairs;
  // Two true tracks over images 1..4 (all pairs), plus one wrong 1:0 - 2:1.
  for (image_t a = 1; a <= 4; ++a) {
    for (image_t b = a + 1; b <= 4; ++b) pairs.push_back({a, b, {{0, 0}, {1, 1}}});
  }
  pairs.push_back({1, 2, {{0, 1}}});
  const TrackBuilderResult result = BuildTracks({}, keypoints, pairs);
  ASSERT_EQ(result.tracks.size(), 2u);
  EXPECT_EQ(result.num_conflicting_components, 1u);
  EXPECT_EQ(result.num_tracks_from_splits, 2u);
  for (point2D_t k = 0; k < 2; ++k) {
    EXPECT_EQ(Elements(result.tracks[k]),
              (std::vector<std::pair<image_t, point2D_t>>{{1, k}, {2, k}, {3, k}, {4, k}}));
  }
}

TEST(TrackBuilder, RandomMatchesNeverPutTwoObservationsInOneImage) {
  constexpr int kImages = 6, kKeypoints = 40;
  const KeypointMap keypoints = GridKeypoints(kImages, kKeypoints);
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> image(1, kImages), kp(0, kKeypoints - 1);
  std::vector<ImagePairMatches> pairs;
  for (int m = 0; m < 600; ++m) {
    const image_t a = image(rng), b = image(rng);
    pairs.push_back({a, b, {{static_cast<point2D_t>(kp(rng)), static_cast<point2D_t>(kp(rng))}}});
  }
  const TrackBuilderResult result = BuildTracks({}, keypoints, pairs);
  EXPECT_GT(result.num_conflicting_components, 0u);
  EXPECT_GT(result.num_self_matches, 0u);
  std::set<std::pair<image_t, point2D_t>> used;
  size_t observations = 0;
  for (const Track& track : result.tracks) {
    EXPECT_GE(track.size(), 2u);
    std::set<image_t> images;
    for (const TrackObservation& obs : track) {
      EXPECT_TRUE(images.insert(obs.image_id).second) << "two observations in one image";
      EXPECT_TRUE(used.insert({obs.image_id, obs.keypoint_idx}).second) << "observation reused";
      ++observations;
    }
  }
  EXPECT_GT(observations, 100u);
}

TEST(TrackBuilder, DeduplicatesExactCoordinates) {
  const std::vector<ImagePairCoordinateMatches> pairs = {
      {1, 2, {{{10.5, 20.5}, {30.25, 40.0}}, {{0.0, 1.0}, {7.0, 8.0}}}},
      {2, 3, {{{30.25, 40.0}, {50.0, 60.0}}}},
      {3, 1, {{{1.0, 2.0}, {-0.0, 1.0}}}},  // -0.0 is the same pixel as 0.0.
  };
  const TrackBuilderResult result = BuildTracksFromCoordinates({}, pairs);
  EXPECT_EQ(result.keypoints.at(1).size(), 2u);
  EXPECT_EQ(result.keypoints.at(2).size(), 2u);
  EXPECT_EQ(result.keypoints.at(3).size(), 2u);
  ASSERT_EQ(result.tracks.size(), 2u);
  EXPECT_EQ(result.tracks[0].size(), 3u);
  EXPECT_EQ(result.tracks[0][1].xy, Eigen::Vector2d(30.25, 40.0));
  EXPECT_EQ(result.tracks[1].size(), 3u);  // (0,1) in 1, (7,8) in 2, (1,2) in 3.
  EXPECT_EQ(result.tracks[1][2].xy, Eigen::Vector2d(1.0, 2.0));
}

TEST(TrackBuilder, BadInputThrows) {
  const KeypointMap keypoints = GridKeypoints(2, 2);
  EXPECT_THROW(BuildTracks({}, keypoints, {{1, 2, {{0, 2}}}}), Error);
  EXPECT_THROW(BuildTracks({}, keypoints, {{1, 7, {{0, 0}}}}), Error);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(BuildTracksFromCoordinates({}, {{1, 2, {{{nan, 0.0}, {1.0, 1.0}}}}}), Error);
  TrackBuilderOptions options;
  options.min_track_length = 1;
  EXPECT_THROW(options.Check(), Error);
}

TEST(TrackBuilder, KeepsTheLongestTracksInTheirOrder) {
  std::vector<Track> tracks;
  for (point2D_t k = 0; k < 100; ++k) {
    Track track;
    const int length = k % 10 == 0 ? 4 : 2;  // Every tenth track is long.
    for (int i = 1; i <= length; ++i) {
      TrackObservation observation;
      observation.image_id = static_cast<image_t>(i);
      observation.keypoint_idx = k;
      track.push_back(observation);
    }
    tracks.push_back(track);
  }
  std::vector<Track> all = tracks;
  EXPECT_EQ(KeepLongestTracks(0, &all), 0u);
  EXPECT_EQ(KeepLongestTracks(100, &all), 0u);
  EXPECT_EQ(all.size(), 100u);
  std::vector<Track> kept = tracks;
  EXPECT_EQ(KeepLongestTracks(30, &kept), 70u);
  ASSERT_EQ(kept.size(), 30u);
  size_t long_tracks = 0;
  for (size_t t = 0; t < kept.size(); ++t) {
    long_tracks += kept[t].size() == 4;
    if (t > 0) {
      EXPECT_LT(kept[t - 1][0].keypoint_idx, kept[t][0].keypoint_idx);  // Order kept.
    }
  }
  EXPECT_EQ(long_tracks, 10u);
  // The short ones kept are spread over the keypoints, not the first 20.
  EXPECT_GT(kept.back()[0].keypoint_idx, 50u);
  std::vector<Track> again = tracks;
  KeepLongestTracks(30, &again);
  for (size_t t = 0; t < kept.size(); ++t) EXPECT_EQ(Elements(kept[t]), Elements(again[t]));
}

}  // namespace
}  // namespace densesfm
