#include "densesfm/util/progress.h"

#include <cstdio>
#include <string>

#include <gtest/gtest.h>

namespace densesfm {
namespace {

TEST(ProgressBar, PlainLinesWhenNotATerminal) {
  std::FILE* out = std::tmpfile();
  ASSERT_NE(out, nullptr);
  {
    ProgressBar bar("matching", 20, out);
    for (int i = 0; i < 20; ++i) bar.Tick();
    bar.SetStatus("3 failed");
  }
  std::rewind(out);
  std::string text;
  char buffer[256];
  while (std::fgets(buffer, sizeof(buffer), out) != nullptr) text += buffer;
  std::fclose(out);
  EXPECT_EQ(text.find('\r'), std::string::npos);
  EXPECT_NE(text.find("matching: 20/20"), std::string::npos);
  EXPECT_NE(text.find("done in"), std::string::npos);
  EXPECT_NE(text.find("3 failed"), std::string::npos);
  // Lines within the first half second show no rate (it would be noise: the
  // twenty ticks take microseconds), the final line does.
  EXPECT_NE(text.find("matching: 2/20 -/s ETA ?"), std::string::npos) << text;
  EXPECT_EQ(text.find("-/s done"), std::string::npos) << text;
}

TEST(ProgressBar, FormatDuration) {
  EXPECT_EQ(ProgressBar::FormatDuration(12.34), "12.3s");
  EXPECT_EQ(ProgressBar::FormatDuration(185), "3m05s");
  EXPECT_EQ(ProgressBar::FormatDuration(3720), "1h02m");
  EXPECT_EQ(ProgressBar::FormatDuration(-1), "?");
}

}  // namespace
}  // namespace densesfm
