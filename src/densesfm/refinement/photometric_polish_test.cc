#include "densesfm/refinement/photometric_polish.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <unordered_map>

#include "densesfm/refinement/refinement_test_util.h"
#include "densesfm/synth/synthetic_scene.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

using refinement_test::ImagesById;
using refinement_test::MakeGtTracks;
using refinement_test::Median;
using refinement_test::QueryErrors;
using refinement_test::SceneOptions;

// Moves only the query keypoints, so each reference stays exact.
void PerturbQueries(double sigma, unsigned seed, Reconstruction* model) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  for (const auto& [point_id, point] : model->Points3D()) {
    const TrackElement& reference = point.track[SelectReferenceElement(*model, point)];
    for (const TrackElement& element : point.track) {
      if (element.image_id == reference.image_id) continue;
      model->GetImage(element.image_id).points2D[element.point2D_idx].xy +=
          Eigen::Vector2d(noise(rng), noise(rng));
    }
  }
}

struct PolishFixture {
  SyntheticScene scene;
  std::vector<cv::Mat> images;
  ImageLoader loader;
  explicit PolishFixture(int num_images = 5)
      : scene(GenerateSyntheticScene(SceneOptions(num_images))), images(ImagesById(scene)) {
    loader = [this](image_t id) { return id < images.size() ? images[id] : cv::Mat(); };
  }
};

TEST(PhotometricPolish, AlignsNoisyQueriesToTheirReference) {
  PolishFixture f;
  // Dense enough that each keypoint has neighbours for the local affine map.
  Reconstruction model = MakeGtTracks(f.scene, 2500, 3, 5, 11);
  const std::vector<double> exact = QueryErrors(f.scene, model);
  ASSERT_GT(exact.size(), 3000u);
  EXPECT_LT(Median(exact), 1e-6);
  PerturbQueries(0.7, 5, &model);
  const double before = Median(QueryErrors(f.scene, model));
  PhotometricPolishOptions options;
  options.max_affine_residual_px = 2.5;  // The neighbours carry the same 0.7 px noise.
  const PhotometricPolishStats stats = PolishTracks(options, f.loader, &model);
  const double after = Median(QueryErrors(f.scene, model));
  std::printf("polish: median query error %.3f -> %.3f px; %s\n", before, after,
              stats.Report().c_str());
  EXPECT_GT(before, 0.7);
  EXPECT_LT(after, 0.25);
  EXPECT_GT(stats.num_aligned, stats.num_queries / 2);
  EXPECT_EQ(stats.num_queries, stats.num_aligned + stats.num_no_affine + stats.num_left_window +
                                   stats.num_aperture + stats.num_low_zncc);
}

TEST(PhotometricPolish, ExactKeypointsStayWithinAFractionOfAPixel) {
  PolishFixture f;
  Reconstruction model = MakeGtTracks(f.scene, 2500, 3, 5, 12);
  const PhotometricPolishStats stats = PolishTracks(PhotometricPolishOptions(), f.loader, &model);
  const std::vector<double> errors = QueryErrors(f.scene, model);
  std::printf("polish of exact tracks: median %.3f px; %s\n", Median(errors),
              stats.Report().c_str());
  EXPECT_GT(stats.num_aligned, 0u);
  EXPECT_LT(Median(errors), 0.1);
}

TEST(PhotometricPolish, SparseTracksWithoutNeighboursAreKept) {
  PolishFixture f;
  Reconstruction model = MakeGtTracks(f.scene, 5, 3, 5, 13);
  PerturbQueries(0.7, 6, &model);
  const std::vector<double> before = QueryErrors(f.scene, model);
  const PhotometricPolishStats stats = PolishTracks(PhotometricPolishOptions(), f.loader, &model);
  EXPECT_EQ(stats.num_aligned, 0u);
  EXPECT_EQ(stats.num_no_affine, stats.num_queries);
  EXPECT_EQ(QueryErrors(f.scene, model), before);
}

TEST(PhotometricPolish, BadInputThrows) {
  PolishFixture f;
  Reconstruction model = MakeGtTracks(f.scene, 50, 3, 5, 14);
  EXPECT_THROW(PolishTracks(PhotometricPolishOptions(), f.loader, nullptr), Error);
  const ImageLoader empty = [](image_t) { return cv::Mat(); };
  EXPECT_THROW(PolishTracks(PhotometricPolishOptions(), empty, &model), Error);
  const ImageLoader small = [](image_t) { return cv::Mat(10, 10, CV_8UC3, cv::Scalar::all(0)); };
  EXPECT_THROW(PolishTracks(PhotometricPolishOptions(), small, &model), Error);
  PhotometricPolishOptions bad;
  bad.min_neighbours = bad.num_neighbours + 1;
  EXPECT_THROW(bad.Check(), Error);
  bad = PhotometricPolishOptions();
  bad.max_shift_px = 0.0;
  EXPECT_THROW(bad.Check(), Error);
}

}  // namespace
}  // namespace densesfm
