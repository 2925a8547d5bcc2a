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
  ImagePairCoordinateMatches ab{1, 2, {{{10.2, 10.3}, {5.5, 6.5}}, {{20.7, 10.9}, {7.5, 6.5}}}};
  ab.matches.push_back({{10.7, 10.9}, {30.0, 6.5}});
  const QuantizedMatches q = QuantizeMatches({ab}, {}, 0.0);
  ASSERT_EQ(q.keypoints.at(1).size(), 2u);  // (10.2, 10.3) and (10.7, 10.9) share pixel (10, 10).
  EXPECT_FLOAT_EQ(q.keypoints.at(1)[0].x(), 10.2f);
  EXPECT_EQ(q.keypoints.at(2).size(), 3u);
  // Pixel (10, 10) has two partners with one vote each; the lower index stays.
  EXPECT_EQ(q.matches[0], (std::vector<std::pair<uint32_t, uint32_t>>{{0, 0}, {1, 1}}));
}

TEST(MatchQuantization, EachKeypointKeepsThePartnerMostMatchesVoteFor) {
  // Image 1's cell (8, 8) collects three raw matches into cell (40, 40) of
  // image 2 and one into cell (44, 40); image 2's cell (40, 40) also gets one
  // vote from cell (20, 8), which its stronger partner outvotes.
  ImagePairCoordinateMatches ab{1, 2, {}};
  for (int i = 0; i < 3; ++i) ab.matches.push_back({{8.0 + 0.3 * i, 8.0}, {40.0, 40.0 + 0.3 * i}});
  ab.matches.push_back({{8.5, 8.5}, {44.0, 40.0}});
  ab.matches.push_back({{20.0, 8.0}, {40.5, 40.5}});
  ab.matches.push_back({{20.0, 8.0}, {60.0, 40.0}});
  const QuantizedMatches q = QuantizeMatches({ab}, {}, 4.0);
  const auto& k1 = q.keypoints.at(1);
  const auto& k2 = q.keypoints.at(2);
  std::set<std::pair<std::pair<float, float>, std::pair<float, float>>> kept;
  for (const auto& [a, b] : q.matches[0]) {
    kept.insert({{k1[a].x(), k1[a].y()}, {k2[b].x(), k2[b].y()}});
  }
  const decltype(kept) expected = {{{8.0f, 8.0f}, {40.0f, 40.0f}}, {{20.0f, 8.0f}, {60.0f, 40.0f}}};
  EXPECT_EQ(kept, expected);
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

}  // namespace
}  // namespace densesfm
