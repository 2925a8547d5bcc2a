#include "densesfm/synth/depth_map.h"

#include <gtest/gtest.h>

#include "densesfm/testing/testing.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

TEST(DepthMap, RoundTripsBitExactlyWithColmapHeader) {
  cv::Mat depth(3, 5, CV_32F);
  for (int i = 0; i < depth.rows; ++i) {
    for (int j = 0; j < depth.cols; ++j) depth.at<float>(i, j) = 0.1f * i + 1.7f * j;
  }
  const auto path = testing::MakeScratchDir() / "d.bin";
  WriteColmapDepthMap(path, depth);
  const std::string contents = ReadFileToString(path);
  EXPECT_EQ(contents.substr(0, 6), "5&3&1&");
  EXPECT_EQ(contents.size(), 6u + 15u * 4u);
  const cv::Mat read = ReadColmapDepthMap(path);
  ASSERT_EQ(read.rows, 3);
  ASSERT_EQ(read.cols, 5);
  EXPECT_EQ(cv::norm(read, depth, cv::NORM_INF), 0.0);
}

TEST(DepthMap, RejectsBadFiles) {
  const auto dir = testing::MakeScratchDir();
  WriteFileAtomically(dir / "short.bin", "2&2&1&abc");
  EXPECT_THROW(ReadColmapDepthMap(dir / "short.bin"), Error);
  WriteFileAtomically(dir / "header.bin", "2&x&1&12345678");
  EXPECT_THROW(ReadColmapDepthMap(dir / "header.bin"), Error);
  WriteFileAtomically(dir / "channels.bin", std::string("1&1&3&") + std::string(12, '\0'));
  EXPECT_THROW(ReadColmapDepthMap(dir / "channels.bin"), Error);
  EXPECT_THROW(ReadColmapDepthMap(dir / "missing.bin"), Error);
  try {
    ReadColmapDepthMap(dir / "short.bin");
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("short.bin"), std::string::npos);
  }
}

}  // namespace
}  // namespace densesfm
