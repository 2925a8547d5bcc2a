#include "densesfm/refinement/feature_map.h"

#include <gtest/gtest.h>

namespace densesfm {
namespace {

TEST(FeatureMap, Placeholder3) { EXPECT_EQ(FeatureMapOptions().NumChannels(), 40); }

}  // namespace
}  // namespace densesfm
