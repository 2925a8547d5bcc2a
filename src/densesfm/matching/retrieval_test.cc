#include "densesfm/matching/retrieval.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "densesfm/matching/match_images.h"
#include "densesfm/synth/synthetic_scene.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

// Descriptors of an image of "place" p: unit rows scattered around the
// place's own prototypes, so images of one place share visual words.
cv::Mat PlaceDescriptors(int place, int image, int rows) {
  cv::RNG prototypes(1000 + place);
  cv::Mat centres(8, 32, CV_32F);
  prototypes.fill(centres, cv::RNG::UNIFORM, 0.0, 1.0);
  cv::RNG noise(77 * place + image);
  cv::Mat d(rows, 32, CV_32F);
  for (int r = 0; r < rows; ++r) {
    cv::Mat row = d.row(r);
    noise.fill(row, cv::RNG::NORMAL, 0.0, 0.05);
    row += centres.row(noise.uniform(0, centres.rows));
    row /= cv::norm(row);
  }
  return d;
}

TEST(Retrieval, ImagesOfOnePlaceAreEachOthersNearest) {
  std::vector<cv::Mat> descriptors;
  for (int place = 0; place < 3; ++place) {
    for (int image = 0; image < 4; ++image) {
      descriptors.push_back(PlaceDescriptors(place, image, 200));
    }
  }
  RetrievalOptions options;
  options.num_words = 16;
  const cv::Mat vocabulary = TrainVocabulary(descriptors, options);
  ASSERT_EQ(vocabulary.rows, 16);
  cv::Mat vlad;
  for (const cv::Mat& d : descriptors) vlad.push_back(VladDescriptor(d, vocabulary));
  for (int i = 0; i < vlad.rows; ++i) EXPECT_NEAR(cv::norm(vlad.row(i)), 1.0, 1e-5);
  EXPECT_EQ(cv::norm(VladDescriptor(cv::Mat(0, 32, CV_32F), vocabulary)), 0.0);
  const std::vector<std::vector<int>> nearest = NearestImages(vlad, 3);
  for (int i = 0; i < vlad.rows; ++i) {
    ASSERT_EQ(nearest[i].size(), 3u);
    for (const int j : nearest[i]) {
      EXPECT_NE(j, i);
      EXPECT_EQ(j / 4, i / 4) << "image " << i << " retrieved " << j;
    }
  }
  options.num_words = 100000;
  EXPECT_THROW(TrainVocabulary(descriptors, options), Error);
}

TEST(Retrieval, PairSelectionModes) {
  EXPECT_EQ(ParsePairSelection("sequential:3").sequential_neighbours, 3);
  for (const char* bad : {"sequential:0", "sequential:", "sequential:x", "vocab"}) {
    EXPECT_THROW(ParsePairSelection(bad), Error) << bad;
  }
  const std::vector<ImagePair> sequential = SequentialPairs({"a", "b", "c", "d"}, 2);
  const std::vector<ImagePair> expected = {
      {"a", "b"}, {"a", "c"}, {"b", "c"}, {"b", "d"}, {"c", "d"}};
  EXPECT_EQ(sequential, expected);
  MatchingOptions options;
  options.pair_selection = "sequential:1";
  PairSelectionSummary summary;
  EXPECT_EQ(SelectPairs(".", {"a", "b", "c"}, options, &summary).size(), 2u);
  EXPECT_EQ(summary.method, "sequential");
}

TEST(Retrieval, SelectsPairsWithinEachSceneOfAMixedFolder) {
  // Two synthetic orbits of different scenes in one folder.
  const std::filesystem::path dir = testing::MakeScratchDir();
  std::vector<std::string> names;
  for (int scene = 0; scene < 2; ++scene) {
    SyntheticSceneOptions options;
    options.num_images = 4;
    options.width = 320;
    options.height = 240;
    options.supersampling = 1;
    options.num_gt_points = 10;
    options.orbit_arc_degrees = 30;
    options.seed = 100 + scene;
    const SyntheticScene rendered = GenerateSyntheticScene(options);
    for (const SyntheticView& view : rendered.views()) {
      const std::string name =
          "s" + std::to_string(scene) + "_" + std::to_string(view.image_id) + ".png";
      ASSERT_TRUE(cv::imwrite((dir / name).string(), view.image));
      names.push_back(name);
    }
  }
  MatchingOptions options;
  options.pair_selection = "retrieval";
  options.retrieval_shortlist = 3;
  options.pair_top_k = 3;
  PairSelectionSummary summary;
  const std::vector<ImagePair> pairs = SelectPairs(dir, names, options, &summary);
  EXPECT_EQ(summary.method, "retrieval");
  EXPECT_LE(summary.num_verified_candidates, 12u);
  EXPECT_GE(pairs.size(), 8u);
  for (const auto& [a, b] : pairs) EXPECT_EQ(a.substr(0, 2), b.substr(0, 2)) << a << " " << b;
}

}  // namespace
}  // namespace densesfm
