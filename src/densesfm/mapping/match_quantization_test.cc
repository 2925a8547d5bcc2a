#include "densesfm/mapping/match_quantization.h"

#include <gtest/gtest.h>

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

}  // namespace
}  // namespace densesfm
