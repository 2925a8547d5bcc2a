#include "densesfm/refinement/track_refinement.h"

#include <chrono>
#include <cstdio>
#include <cstdlib>

#include <gtest/gtest.h>

#include "densesfm/refinement/refinement_test_util.h"

namespace densesfm {
namespace {

using refinement_test::ErrorsOf;
using refinement_test::Median;

struct Outcome {
  double median_before = 0.0;
  double median_after = 0.0;
  double median_top_half = 0.0;     // Queries with the higher confidences.
  double median_bottom_half = 0.0;
  double tracks_per_second = 0.0;
  TrackRefinementStats stats;
};

const SyntheticScene& Scene() {
  static const SyntheticScene scene = GenerateSyntheticScene(refinement_test::SceneOptions());
  return scene;
}

const FeatureMapSet& Maps(const FeatureMapOptions& options, const Reconstruction& model) {
  static std::map<std::pair<int, bool>, FeatureMapSet> cache;
  const auto key = std::make_pair(static_cast<int>(options.type), options.center_channels);
  auto it = cache.find(key);
  if (it == cache.end()) {
    const std::vector<cv::Mat> images = refinement_test::ImagesById(Scene());
    it = cache
             .emplace(key, ComputeFeatureMaps(
                               options, [&](image_t id) { return images[id]; }, model))
             .first;
  }
  return it->second;
}

Outcome RunOnGt(const TrackRefinementOptions& options, double noise, int num_tracks,
                unsigned seed = 1) {
  const Reconstruction gt = refinement_test::MakeGtTracks(Scene(), num_tracks, 3, 6, seed);
  Reconstruction model = gt;
  refinement_test::PerturbKeypoints(noise, seed + 100, &model);
  const Reconstruction perturbed = model;
  std::vector<ObservationRefinement> details;
  Outcome outcome;
  outcome.stats = RefineTracks(options, Maps(options.features, model), &model, {}, &details);
  outcome.tracks_per_second = outcome.stats.TracksPerSecond();
  const auto after = refinement_test::RelativeQueryErrors(Scene(), model, details);
  const auto before = refinement_test::RelativeQueryErrors(Scene(), perturbed, details);
  outcome.median_before = Median(ErrorsOf(before));
  outcome.median_after = Median(ErrorsOf(after));
  std::vector<refinement_test::QueryError> sorted = after;
  std::sort(sorted.begin(), sorted.end(),
            [](const auto& a, const auto& b) { return a.confidence > b.confidence; });
  const auto half = static_cast<std::ptrdiff_t>(sorted.size() / 2);
  outcome.median_top_half = Median(ErrorsOf({sorted.begin(), sorted.begin() + half}));
  outcome.median_bottom_half = Median(ErrorsOf({sorted.begin() + half, sorted.end()}));
  return outcome;
}

void Print(const char* label, const Outcome& o) {
  std::printf("%-40s before %.3f after %.3f | top-50%% %.3f bottom-50%% %.3f | %.0f tracks/s\n",
              label, o.median_before, o.median_after, o.median_top_half, o.median_bottom_half,
              o.tracks_per_second);
}

// Measurement sweep, run by hand: --gtest_also_run_disabled_tests.
TEST(TrackRefinement, DISABLED_Sweep) {
  for (const FeatureMapType type :
       {FeatureMapType::kIntensityGradient, FeatureMapType::kLocalJet, FeatureMapType::kDaisy}) {
    for (const int stride : {1, 2}) {
      for (const double noise : {1.0, 2.0}) {
        TrackRefinementOptions options;
        options.features.type = type;
        options.matcher.query_stride = stride;
        const Outcome o = RunOnGt(options, noise, 400);
        const std::string label = fmt::format("{} stride {} noise {}", FeatureMapTypeName(type),
                                              stride, noise);
        Print(label.c_str(), o);
      }
    }
  }
}

}  // namespace
}  // namespace densesfm

namespace densesfm {
namespace {

TEST(TrackRefinement, DISABLED_Diagnose) {
  const char* env_type = std::getenv("FT");
  TrackRefinementOptions base;
  base.features.type = env_type ? FeatureMapTypeFromName(env_type) : FeatureMapType::kDaisy;
  if (const char* s = std::getenv("STRIDE")) base.matcher.query_stride = std::atoi(s);
  if (const char* s = std::getenv("ENC")) base.matcher.encoding_sigma = std::atof(s);
  if (const char* s = std::getenv("FLOOR")) base.matcher.anchor_floor = std::atof(s);
  if (const char* s = std::getenv("TEMP")) base.matcher.kernel_temperature = std::atof(s);
  if (const char* s = std::getenv("NOISE")) base.matcher.gp_noise = std::atof(s);
  if (const char* s = std::getenv("ANCH")) base.matcher.num_anchors = std::atoi(s);
  for (const int ref_window : {1, 7}) {
    for (const double noise : {0.0, 1.0, 2.0}) {
      TrackRefinementOptions options = base;
      options.matcher.reference_window = ref_window;
      const Outcome o = RunOnGt(options, noise, 300);
      const std::string label = fmt::format("ref window {} noise {}", ref_window, noise);
      Print(label.c_str(), o);
    }
  }
}

}  // namespace
}  // namespace densesfm
