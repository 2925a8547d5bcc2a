#include "densesfm/util/string_util.h"

#include <gtest/gtest.h>

namespace densesfm {
namespace {

TEST(StringUtil, SplitWhitespaceDropsEmptyTokens) {
  EXPECT_EQ(SplitWhitespace("  a \t b  c "), (std::vector<std::string>{"a", "b", "c"}));
  EXPECT_TRUE(SplitWhitespace("   ").empty());
}

TEST(StringUtil, SplitKeepsEmptyFields) {
  EXPECT_EQ(Split("a,,b", ','), (std::vector<std::string>{"a", "", "b"}));
}

TEST(StringUtil, ParseDoubleIsStrict) {
  EXPECT_DOUBLE_EQ(*ParseDouble("1e-3"), 1e-3);
  EXPECT_DOUBLE_EQ(*ParseDouble(" -2.5 "), -2.5);
  EXPECT_FALSE(ParseDouble("1.0x"));
  EXPECT_FALSE(ParseDouble("nan"));
  EXPECT_FALSE(ParseDouble("inf"));
  EXPECT_FALSE(ParseDouble(""));
}

TEST(StringUtil, ParseIntegers) {
  EXPECT_EQ(*ParseInt("-12"), -12);
  EXPECT_EQ(*ParseUnsigned("18446744073709551615"), 18446744073709551615ull);
  EXPECT_FALSE(ParseUnsigned("-1"));
  EXPECT_FALSE(ParseInt("3.5"));
}

TEST(StringUtil, ParseDoubleList) {
  EXPECT_EQ(*ParseDoubleList("500,500.5,320,240"), (std::vector<double>{500, 500.5, 320, 240}));
  EXPECT_FALSE(ParseDoubleList("1,,2"));
}

}  // namespace
}  // namespace densesfm
