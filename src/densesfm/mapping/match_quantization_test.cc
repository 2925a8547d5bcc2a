#include "densesfm/mapping/match_quantization.h"

#include <gtest/gtest.h>

namespace densesfm {
namespace {

TEST(MatchQuantization, SnapsToGridAndSharesKeypointsAcrossPairs) {
  ImagePairMatches ab{1, 2, {{{10.9f, 21.2f}, {100.0f, 50.0f}, 1.0f}}};
  ImagePairMatches ac{1, 3, {{{11.7f, 22.4f}, {30.0f, 30.0f}, 1.0f}}};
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
  ImagePairMatches ab{1, 2, {}};
  for (int i = 0; i < 5; ++i) {
    ab.matches.push_back({{10.0f + 0.1f * i, 10.0f}, {40.0f, 40.0f + 0.2f * i}, 1.0f});
  }
  const QuantizedMatches q = QuantizeMatches({ab}, {}, 4.0);
  EXPECT_EQ(q.keypoints.at(1).size(), 1u);
  EXPECT_EQ(q.keypoints.at(2).size(), 1u);
  EXPECT_EQ(q.matches[0].size(), 1u);
}

TEST(MatchQuantization, RadiusZeroOnlyDeduplicatesPixels) {
  ImagePairMatches ab{1, 2, {{{10.2f, 10.3f}, {5.5f, 6.5f}, 1.0f}, {{10.7f, 10.9f}, {7.5f, 6.5f}, 1.0f}}};
  const QuantizedMatches q = QuantizeMatches({ab}, {}, 0.0);
  ASSERT_EQ(q.keypoints.at(1).size(), 1u);  // Same integer pixel (10, 10).
  EXPECT_FLOAT_EQ(q.keypoints.at(1)[0].x(), 10.2f);
  EXPECT_EQ(q.keypoints.at(2).size(), 2u);
  EXPECT_EQ(q.matches[0].size(), 2u);
}

}  // namespace
}  // namespace densesfm
