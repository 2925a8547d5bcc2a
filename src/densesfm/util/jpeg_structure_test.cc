#include "densesfm/util/jpeg_structure.h"

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

namespace densesfm {
namespace {

std::string EncodeJpeg(bool progressive) {
  cv::Mat image(48, 64, CV_8UC3);
  cv::randu(image, cv::Scalar::all(0), cv::Scalar::all(255));
  std::vector<uchar> bytes;
  std::vector<int> params = {cv::IMWRITE_JPEG_QUALITY, 90};
  // Restart markers inside the scan and several progressive scans.
  params.insert(params.end(), {cv::IMWRITE_JPEG_RST_INTERVAL, 2});
  if (progressive) params.insert(params.end(), {cv::IMWRITE_JPEG_PROGRESSIVE, 1});
  EXPECT_TRUE(cv::imencode(".jpg", image, bytes, params));
  return std::string(bytes.begin(), bytes.end());
}

TEST(JpegStructure, AcceptsCompleteBaselineAndProgressiveFiles) {
  for (const bool progressive : {false, true}) {
    const std::string jpeg = EncodeJpeg(progressive);
    EXPECT_EQ(JpegStructureProblem(jpeg), std::nullopt) << progressive;
    // Data after the end-of-image marker (camera trailers) is not a problem.
    EXPECT_EQ(JpegStructureProblem(jpeg + "trailer"), std::nullopt) << progressive;
  }
}

TEST(JpegStructure, FindsEveryTruncation) {
  for (const bool progressive : {false, true}) {
    const std::string jpeg = EncodeJpeg(progressive);
    // Every cut, from inside the headers to just before the final marker byte.
    for (size_t size = 0; size + 1 < jpeg.size(); ++size) {
      const auto problem = JpegStructureProblem(std::string_view(jpeg).substr(0, size));
      ASSERT_TRUE(problem.has_value()) << size << " of " << jpeg.size();
    }
  }
  const std::string jpeg = EncodeJpeg(false);
  EXPECT_EQ(JpegStructureProblem(jpeg.substr(0, jpeg.size() / 2)),
            "truncated: ends inside compressed data");
  EXPECT_EQ(JpegStructureProblem(jpeg.substr(0, 30)),
            "truncated: ends before the compressed image data");
  EXPECT_EQ(JpegStructureProblem("random bytes, not an image"),
            "not a JPEG stream (no start-of-image marker)");
  EXPECT_EQ(JpegStructureProblem(""), "not a JPEG stream (no start-of-image marker)");
}

TEST(JpegStructure, RecognisesJpegExtensions) {
  EXPECT_TRUE(HasJpegExtension("a.jpg"));
  EXPECT_TRUE(HasJpegExtension("dir/B.JPEG"));
  EXPECT_FALSE(HasJpegExtension("c.png"));
  EXPECT_FALSE(HasJpegExtension("jpg"));
}

}  // namespace
}  // namespace densesfm
