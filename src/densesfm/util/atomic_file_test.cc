#include "densesfm/util/atomic_file.h"

#include <gtest/gtest.h>

#include "densesfm/testing/testing.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

TEST(AtomicFile, CommitReplacesTarget) {
  const auto dir = testing::MakeScratchDir();
  WriteFileAtomically(dir / "a.txt", "old");
  WriteFileAtomically(dir / "a.txt", "new contents");
  EXPECT_EQ(ReadFileToString(dir / "a.txt"), "new contents");
  // No temporary files are left behind.
  size_t files = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    (void)entry;
    ++files;
  }
  EXPECT_EQ(files, 1u);
}

TEST(AtomicFile, AbandonedWriterLeavesNothing) {
  const auto dir = testing::MakeScratchDir();
  {
    AtomicFileWriter writer(dir / "b.txt");
    writer.stream() << "partial";
  }
  EXPECT_TRUE(std::filesystem::is_empty(dir));
}

TEST(AtomicFile, ErrorsNameTheFile) {
  try {
    ReadFileToString("/nonexistent-densesfm/x.txt");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent-densesfm/x.txt"), std::string::npos);
  }
}

}  // namespace
}  // namespace densesfm
