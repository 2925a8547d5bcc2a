#include "densesfm/util/shard.h"

#include <gtest/gtest.h>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

TEST(Shard, BlocksCoverTheListInOrder) {
  for (const size_t total : {0u, 1u, 3u, 10u, 1001u}) {
    for (int count : {1, 2, 4, 7}) {
      size_t next = 0;
      for (int index = 0; index < count; ++index) {
        const auto [begin, end] = Shard{index, count}.Range(total);
        EXPECT_EQ(begin, next);
        EXPECT_LE(end - begin, total / count + 1);
        EXPECT_GE(end - begin, total / count);
        next = end;
      }
      EXPECT_EQ(next, total);
    }
  }
}

TEST(Shard, ParsesIndexOverCount) {
  const Shard shard = ParseShard("2/4", "--shard");
  EXPECT_EQ(shard.index, 2);
  EXPECT_EQ(shard.count, 4);
  EXPECT_EQ(shard.ToString(), "2/4");
  EXPECT_TRUE(ParseShard("0/1", "--shard").IsWhole());
}

TEST(Shard, RejectsMalformedText) {
  for (const char* text : {"", "4", "4/4", "-1/4", "1/0", "a/b", "1/4x", "1//4"}) {
    try {
      ParseShard(text, "--shard");
      ADD_FAILURE() << text;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("--shard '"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace densesfm
