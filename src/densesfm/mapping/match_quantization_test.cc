#include "densesfm/mapping/match_quantization.h"

#include <algorithm>
#include <iterator>
#include <set>

#include <gtest/gtest.h>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

TEST(MatchQuantization, SnapsToGridAndSharesKeypointsAcrossPairs) {
  ImagePairCoordinateMatches ab{1, 2, {{{10.9, 21.2}, {100.0, 50.0}}}};
  ImagePairCoordinateMatches ac{1, 3, {{{11.7, 22.4}, {30.0, 30.0}}}};
  // Scale 2: the grid step is r * s = 8 original pixels for image 1.
  const QuantizedMatches q = QuantizeMatches({ab, ac}, {{1, 2.0}, {2, 1.0}, {3, 1.0}}, 4.0);
  // (10.9, 21.2) and (11.7, 22.4) both snap to (8, 24).
  ASSERT_EQ(q.keypoints.at(1).size(), 1u);
  EXPECT_FLOAT_EQ(q.keypoints.at(1)[0].x(), 8.0f);
  EXPECT_FLOAT_EQ(q.keypoints.at(1)[0].y(), 24.0f);
  EXPECT_EQ(q.matches[0], (std::vector<std::pair<uint32_t, uint32_t>>{{0, 0}}));
  EXPECT_EQ(q.matches[1], (std::vector<std::pair<uint32_t, uint32_t>>{{0, 0}}));
  EXPECT_FLOAT_EQ(q.keypoints.at(2)[0].x(), 100.0f);
  EXPECT_FLOAT_EQ(q.keypoints.at(3)[0].y(), 32.0f);
}

TEST(MatchQuantization, DuplicateMatchesCollapse) {
  ImagePairCoordinateMatches ab{1, 2, {}};
  for (int i = 0; i < 5; ++i) {
    ab.matches.push_back({{10.0 + 0.1 * i, 10.0}, {40.0, 40.0 + 0.2 * i}});
  }
  const QuantizedMatches q = QuantizeMatches({ab}, {}, 4.0);
  EXPECT_EQ(q.keypoints.at(1).size(), 1u);
  EXPECT_EQ(q.keypoints.at(2).size(), 1u);
  EXPECT_EQ(q.matches[0].size(), 1u);
}

TEST(MatchQuantization, RadiusZeroOnlyDeduplicatesPixels) {
  ImagePairCoordinateMatches ab{1, 2, {{{10.2, 10.3}, {5.5, 6.5}}, {{10.7, 10.9}, {7.5, 6.5}}}};
  const QuantizedMatches q = QuantizeMatches({ab}, {}, 0.0);
  ASSERT_EQ(q.keypoints.at(1).size(), 1u);  // Same integer pixel (10, 10).
  EXPECT_FLOAT_EQ(q.keypoints.at(1)[0].x(), 10.2f);
  EXPECT_EQ(q.keypoints.at(2).size(), 2u);
  EXPECT_EQ(q.matches[0].size(), 2u);
}

TEST(MatchQuantization, CapUsesConsistentKeypointSubsetsAndKeepsSmallPairs) {
  // Images 1, 2, 3 see the same 2,000 points (one keypoint each per image);
  // pair (1, 4) has only 50 matches.
  std::vector<ImagePairCoordinateMatches> pairs = {{1, 2, {}}, {2, 3, {}}, {1, 3, {}}, {1, 4, {}}};
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector2d xy(8.0 * (i % 50), 8.0 * (i / 50));
    pairs[0].matches.push_back({xy, xy});
    pairs[1].matches.push_back({xy, xy});
    pairs[2].matches.push_back({xy, xy});
    if (i < 50) pairs[3].matches.push_back({xy, xy + Eigen::Vector2d(1.0, 0.0)});
  }
  const QuantizedMatches q = QuantizeMatches(pairs, {}, 0.0);
  QuantizedMatches uncapped = q;
  EXPECT_EQ(CapMatchesPerPair(pairs, 0, &uncapped), 0u);
  EXPECT_EQ(uncapped.matches, q.matches);

  QuantizedMatches capped = q;
  const size_t removed = CapMatchesPerPair(pairs, 500, &capped);
  for (int p = 0; p < 3; ++p) {
    // About 500 kept (binomial sd ~19).
    EXPECT_NEAR(static_cast<double>(capped.matches[p].size()), 500.0, 80.0) << p;
  }
  EXPECT_EQ(capped.matches[3].size(), 50u);  // Under the cap: untouched.
  // Consistent subsets: a keypoint of image 2 kept in (1, 2) with the same
  // threshold as (2, 3) is there exactly when its partner in image 1 and in
  // image 3 pass too, so the kept keypoints of image 2 in (1, 2) and (2, 3)
  // overlap far more than independent draws would (~25 %).
  std::set<uint32_t> image2_in_12, image2_in_23, both;
  for (const auto& [a, b] : capped.matches[0]) image2_in_12.insert(b);
  for (const auto& [a, b] : capped.matches[1]) image2_in_23.insert(a);
  std::set_intersection(image2_in_12.begin(), image2_in_12.end(), image2_in_23.begin(),
                        image2_in_23.end(), std::inserter(both, both.begin()));
  EXPECT_GT(static_cast<double>(both.size()), 0.4 * static_cast<double>(image2_in_12.size()));
  size_t before = 0, after = 0;
  for (int p = 0; p < 4; ++p) before += q.matches[p].size(), after += capped.matches[p].size();
  EXPECT_EQ(before - after, removed);
  // Deterministic.
  QuantizedMatches again = q;
  CapMatchesPerPair(pairs, 500, &again);
  EXPECT_EQ(again.matches, capped.matches);
  // Mismatched inputs are an error, not a crash.
  pairs.pop_back();
  EXPECT_THROW(CapMatchesPerPair(pairs, 500, &again), Error);
}

TEST(MatchQuantization, BudgetKeepsTheMatchesOfMultiViewTracks) {
  // Keypoints 0-4 of images 1, 2, 3 form three-view tracks (each matched in
  // two pairs); keypoints 5-9 of images 1 and 2 are matched in (1, 2) only.
  QuantizedMatches q;
  for (image_t id = 1; id <= 3; ++id) q.keypoints[id].assign(10, Eigen::Vector2f::Zero());
  std::vector<ImagePairCoordinateMatches> pairs(3);
  pairs[0].image_id1 = 1, pairs[0].image_id2 = 2;
  pairs[1].image_id1 = 2, pairs[1].image_id2 = 3;
  pairs[2].image_id1 = 1, pairs[2].image_id2 = 3;
  q.matches.resize(3);
  for (uint32_t k = 0; k < 5; ++k) {
    for (auto& matches : q.matches) matches.emplace_back(k, k);
  }
  for (uint32_t k = 5; k < 10; ++k) q.matches[0].emplace_back(k, k);
  const auto total = [](const QuantizedMatches& x) {
    size_t n = 0;
    for (const auto& matches : x.matches) n += matches.size();
    return n;
  };
  QuantizedMatches unchanged = q;
  EXPECT_EQ(KeepMultiViewMatches(pairs, 0, &unchanged), 0u);
  EXPECT_EQ(KeepMultiViewMatches(pairs, 20, &unchanged), 0u);
  EXPECT_EQ(unchanged.matches, q.matches);

  QuantizedMatches tracks_only = q;
  EXPECT_EQ(KeepMultiViewMatches(pairs, 15, &tracks_only), 5u);
  for (const auto& matches : tracks_only.matches) {
    ASSERT_EQ(matches.size(), 5u);
    for (const auto& [a, b] : matches) EXPECT_LT(a, 5u);
  }
  // Room for two more: some two-view matches join, never more than fit.
  QuantizedMatches some_more = q;
  KeepMultiViewMatches(pairs, 17, &some_more);
  EXPECT_GE(total(some_more), 15u);
  EXPECT_LE(total(some_more), 20u);
  // Less than the tracks: a consistent share of them, no two-view match.
  QuantizedMatches fewer = q;
  KeepMultiViewMatches(pairs, 10, &fewer);
  EXPECT_LT(total(fewer), 15u);
  for (const auto& matches : fewer.matches) {
    for (const auto& [a, b] : matches) EXPECT_LT(a, 5u);
  }
  pairs.pop_back();
  EXPECT_THROW(KeepMultiViewMatches(pairs, 10, &fewer), Error);
}

}  // namespace
}  // namespace densesfm
