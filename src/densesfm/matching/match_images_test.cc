#include "densesfm/matching/match_images.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "densesfm/matching/image_loader.h"
#include "densesfm/matching/test_scenes.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

TEST(ImageLoader, ConvertsGreyRgba16BitAndReportsCorruptFiles) {
  const auto dir = testing::MakeScratchDir();
  cv::Mat grey16(30, 40, CV_16UC1, cv::Scalar(65535));
  cv::imwrite((dir / "g16.png").string(), grey16);
  cv::Mat rgba(30, 40, CV_8UC4, cv::Scalar(10, 20, 30, 255));
  cv::imwrite((dir / "rgba.png").string(), rgba);
  WriteFileAtomically(dir / "bad.jpg", "not a jpeg");

  const auto g = LoadMatchImage(dir, "g16.png", 840);
  ASSERT_TRUE(g);
  EXPECT_EQ(g->image.type(), CV_8UC3);
  EXPECT_EQ(g->image.at<cv::Vec3b>(0, 0), cv::Vec3b(255, 255, 255));
  EXPECT_EQ(g->OriginalSize(), cv::Size(40, 30));
  const auto c = LoadMatchImage(dir, "rgba.png", 20);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->image.size(), cv::Size(20, 16));  // Longest side 20, even sizes.
  EXPECT_EQ(c->OriginalSize(), cv::Size(40, 30));
  EXPECT_EQ(c->image.at<cv::Vec3b>(5, 5), cv::Vec3b(10, 20, 30));
  EXPECT_FALSE(LoadMatchImage(dir, "bad.jpg", 840));
  EXPECT_FALSE(LoadMatchImage(dir, "missing.png", 840));
}

TEST(Pairs, ReadPairsFileAndExhaustive) {
  const auto dir = testing::MakeScratchDir();
  WriteFileAtomically(dir / "pairs.txt",
                      "# comment\na.png b.png\n\nb.png a.png\nc.png c.png\nb.png c.png\n");
  const auto pairs = ReadPairsFile(dir / "pairs.txt", {"a.png", "b.png", "c.png"});
  ASSERT_EQ(pairs.size(), 2u);
  EXPECT_EQ(pairs[1], ImagePair("b.png", "c.png"));
  WriteFileAtomically(dir / "bad.txt", "a.png b.png\na.png\n");
  try {
    ReadPairsFile(dir / "bad.txt");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.txt:2:"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadPairsFile(dir / "pairs.txt", {"a.png"}), Error);
  EXPECT_EQ(ExhaustivePairs({"a", "b", "c", "d"}).size(), 6u);
  MatchingOptions options;
  EXPECT_EQ(SelectPairs(dir, {"a", "b", "c"}, options).size(), 3u);
}

TEST(MatchImages, StoresMatchesRecordsFailuresAndResumes) {
  const auto root = testing::MakeScratchDir();
  const auto images = root / "images";
  CreateDirectories(images);
  const auto pair = test::MakeCornerPair(cv::Size(320, 240), 21);
  cv::imwrite((images / "a.png").string(), pair.a);
  cv::imwrite((images / "b.png").string(), pair.b);
  cv::imwrite((images / "black.png").string(), cv::Mat(240, 320, CV_8UC3, cv::Scalar(0, 0, 0)));
  WriteFileAtomically(images / "corrupt.jpg", "garbage");
  const auto names = ListImages(images);
  ASSERT_EQ(names, (std::vector<std::string>{"a.png", "b.png", "black.png", "corrupt.jpg"}));
  const std::vector<ImagePair> pairs = {
      {"a.png", "b.png"}, {"a.png", "black.png"}, {"corrupt.jpg", "b.png"}};
  MatchStore store(root / "matches");
  MatchingOptions options;
  const MatchSummary first = MatchImages(images, names, pairs, options, store);
  EXPECT_EQ(first.num_computed, 3);
  EXPECT_EQ(first.num_failed, 2);
  EXPECT_GT(first.num_matches, 1000u);
  const PairMatches ab = store.Read("a.png", "b.png");
  ASSERT_TRUE(ab.ok());
  size_t good = 0;
  for (const PointMatch& m : ab.matches) {
    good += (pair.Gt({m.xa, m.ya}) - Eigen::Vector2d(m.xb, m.yb)).norm() <= 3.0;
  }
  EXPECT_GE(static_cast<double>(good) / ab.matches.size(), 0.9);
  EXPECT_NE(store.Read("a.png", "black.png").failure.find("pair failed"), std::string::npos);
  EXPECT_NE(store.Read("corrupt.jpg", "b.png").failure.find("corrupt.jpg"), std::string::npos);

  const MatchSummary second = MatchImages(images, names, pairs, options, store);
  EXPECT_EQ(second.num_skipped, 3);
  EXPECT_EQ(second.num_computed, 0);
}

}  // namespace
}  // namespace densesfm
