// Scores models of the same images by the epipolar consistency of SIFT
// matches that none of them used (docs/BENCHMARKS.md, "What did not help"):
// for every pair of images registered in all models, mutual-nearest-neighbour
// SIFT matches; those within MAX_PX Sampson distance under every model are
// kept, and each model gets their mean squared and mean Sampson distance
// (pixels^2, pixels). Lower means relative poses and intrinsics more
// consistent with the independent matches.
//
//   pose_consistency_probe IMAGES MAX_IMAGE_SIZE MAX_PX MODEL...
#include <algorithm>
#include <cmath>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "densesfm/io/colmap_model.h"
#include "densesfm/pipeline/image_features.h"
#include "densesfm/scene/reconstruction.h"

namespace densesfm {
namespace {

using Features = std::vector<std::shared_ptr<const ImageFeatures>>;

struct Scores {
  std::vector<double> sum_squared, sum;
  size_t kept = 0, total = 0;
};

// Names of the images every model holds.
std::vector<std::string> CommonImages(const std::vector<Reconstruction>& models) {
  std::vector<std::string> names;
  for (const auto& [id, image] : models[0].Images()) {
    bool everywhere = true;
    for (const Reconstruction& m : models) everywhere &= m.FindImageWithName(image.name) != nullptr;
    if (everywhere) names.push_back(image.name);
  }
  return names;
}

Features LoadFeatures(const std::string& image_dir, const std::vector<std::string>& names,
                      const MatchingOptions& matching) {
  Features features(names.size());
#pragma omp parallel for schedule(dynamic, 1)
  for (size_t k = 0; k < names.size(); ++k) {
    auto f = LoadImageFeatures(image_dir, names[k], matching, false);
    if (f) features[k] = std::make_shared<const ImageFeatures>(std::move(*f));
  }
  return features;
}

// Adds the SIFT matches of images a and b that every model puts within max_px.
void ScorePair(const std::vector<Reconstruction>& models, const std::string& name_a,
               const std::string& name_b, const ImageFeatures& a, const ImageFeatures& b,
               double ratio, double max_px, Scores* scores) {
  const auto matches = MatchSiftFeatures(a.sift, b.sift, ratio);
  scores->total += matches.size();
  std::vector<const Image*> images_a, images_b;
  for (const Reconstruction& model : models) {
    images_a.push_back(model.FindImageWithName(name_a));
    images_b.push_back(model.FindImageWithName(name_b));
  }
  std::vector<double> d(models.size());
  for (const auto& [i, j] : matches) {
    bool inlier = true;
    for (size_t m = 0; m < models.size(); ++m) {
      const Image& ia = *images_a[m];
      const Image& ib = *images_b[m];
      d[m] = SampsonDistancePx(models[m].CameraOf(ia), ia, a.xy[i], models[m].CameraOf(ib), ib,
                               b.xy[j]);
      inlier &= std::isfinite(d[m]) && d[m] <= max_px;
    }
    if (!inlier) continue;
    ++scores->kept;
    for (size_t m = 0; m < models.size(); ++m) {
      scores->sum_squared[m] += d[m] * d[m];
      scores->sum[m] += d[m];
    }
  }
}

}  // namespace
}  // namespace densesfm

int main(int argc, char** argv) {
  using namespace densesfm;
  if (argc < 5) {
    std::cerr << "usage: pose_consistency_probe IMAGES MAX_IMAGE_SIZE MAX_PX MODEL...\n";
    return 2;
  }
  try {
    MatchingOptions matching;
    matching.max_image_size = std::stoi(argv[2]);
    const double max_px = std::stod(argv[3]);
    std::vector<Reconstruction> models;
    for (int k = 4; k < argc; ++k) models.push_back(ReadColmapModel(argv[k]));
    const std::vector<std::string> names = CommonImages(models);
    const Features features = LoadFeatures(argv[1], names, matching);
    Scores scores;
    scores.sum_squared.assign(models.size(), 0.0);
    scores.sum.assign(models.size(), 0.0);
    for (size_t a = 0; a < names.size(); ++a) {
      for (size_t b = a + 1; b < names.size(); ++b) {
        if (!features[a] || !features[b]) continue;
        ScorePair(models, names[a], names[b], *features[a], *features[b], matching.sift_ratio,
                  max_px, &scores);
      }
    }
    std::cout << fmt::format("{} images, {} of {} SIFT matches within {} px under every model\n",
                             names.size(), scores.kept, scores.total, max_px);
    const double kept = static_cast<double>(std::max<size_t>(scores.kept, 1));
    for (size_t m = 0; m < models.size(); ++m) {
      std::cout << fmt::format("{:.6f} {:.5f} {}\n", scores.sum_squared[m] / kept,
                               scores.sum[m] / kept, argv[4 + m]);
    }
  } catch (const std::exception& e) {
    std::cerr << "pose_consistency_probe: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
