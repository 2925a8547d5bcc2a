// EpiPM against the exact ground truth of the ray-cast synthetic scenes:
// precision of verified matches (within 1 / 3 px) and coverage of covisible
// pixels, on orbit, forward-motion and texture-poor pairs.

#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include "densesfm/matching/epipm.h"
#include "densesfm/matching/sampling.h"
#include "densesfm/synth/synthetic_scene.h"

namespace densesfm {
namespace {

struct PairQuality {
  size_t matches = 0;
  double within1 = 0, within3 = 0;
  double coverage = 0;  // Covisible A cells with certainty >= threshold.
  double coverage_precision3 = 0;  // Of those, share within 3 px.
};

PairQuality Measure(const SyntheticSceneOptions& scene_options, const char* label) {
  const SyntheticScene scene = GenerateSyntheticScene(scene_options);
  const SyntheticView& va = scene.views()[0];
  const SyntheticView& vb = scene.views()[1];
  MatchingOptions options;
  options.num_threads = 2;
  EpiPMMatcher matcher(options);
  const DenseWarp warp = matcher.Match({"a", va.image, {}}, {"b", vb.image, {}});
  EXPECT_TRUE(warp.ok()) << label << ": " << warp.failure;
  PairQuality q;
  if (!warp.ok()) return q;
  const auto matches =
      SampleMatches(warp, MakeSamplingOptions(options, warp, matcher.SampleThreshold()));
  q.matches = matches.size();
  for (const PointMatch& m : matches) {
    const auto gt = scene.Correspondence(va.image_id, vb.image_id, Eigen::Vector2d(m.xa, m.ya));
    // Matches onto hidden surfaces count as wrong.
    const double err = gt ? (*gt - Eigen::Vector2d(m.xb, m.yb)).norm() : 1e9;
    q.within1 += err <= 1.0;
    q.within3 += err <= 3.0;
  }
  if (q.matches > 0) {
    q.within1 /= q.matches;
    q.within3 /= q.matches;
  }
  size_t covisible = 0, covered = 0, covered_good = 0;
  for (int j = 0; j < warp.grid_a.height; ++j) {
    for (int i = 0; i < warp.grid_a.width; ++i) {
      const cv::Point2d p = warp.GridToOriginalA(i, j);
      const auto gt = scene.Correspondence(va.image_id, vb.image_id, Eigen::Vector2d(p.x, p.y));
      if (!gt) continue;
      ++covisible;
      if (warp.cert_ab.at<float>(j, i) < matcher.SampleThreshold()) continue;
      ++covered;
      const cv::Vec2f w = warp.warp_ab.at<cv::Vec2f>(j, i);
      covered_good += (Eigen::Vector2d(w[0], w[1]) - *gt).norm() <= 3.0;
    }
  }
  q.coverage = covisible ? static_cast<double>(covered) / covisible : 0;
  q.coverage_precision3 = covered ? static_cast<double>(covered_good) / covered : 0;
  spdlog::info("{}: {} verified matches, {:.1f}% within 1 px, {:.1f}% within 3 px; coverage "
               "{:.1f}% of covisible cells ({:.1f}% of them within 3 px)",
               label, q.matches, 100 * q.within1, 100 * q.within3, 100 * q.coverage,
               100 * q.coverage_precision3);
  return q;
}

SyntheticSceneOptions TwoViews() {
  SyntheticSceneOptions o;
  o.num_images = 2;
  o.width = 480;
  o.height = 360;
  o.focal_length = 450;
  o.noise_sigma = 1.0;
  o.seed = 11;
  return o;
}

TEST(SyntheticAccuracy, TexturedOrbitPair) {
  SyntheticSceneOptions o = TwoViews();
  o.orbit_arc_degrees = 20;
  const PairQuality q = Measure(o, "orbit 20 deg");
  EXPECT_GT(q.matches, 2000u);
  EXPECT_GE(q.within3, 0.95);
  EXPECT_GE(q.within1, 0.8);
  EXPECT_GE(q.coverage, 0.5);
}

TEST(SyntheticAccuracy, TexturedForwardPair) {
  SyntheticSceneOptions o = TwoViews();
  o.camera_path = SyntheticSceneOptions::CameraPath::kForward;
  o.forward_distance = 1.0;
  const PairQuality q = Measure(o, "forward 1.0");
  EXPECT_GT(q.matches, 2000u);
  EXPECT_GE(q.within3, 0.95);
  EXPECT_GE(q.within1, 0.8);
  EXPECT_GE(q.coverage, 0.5);
}

TEST(SyntheticAccuracy, TexturePoorPairIsReported) {
  SyntheticSceneOptions o = TwoViews();
  o.orbit_arc_degrees = 20;
  o.texture_contrast = 0.04;
  // Coverage is expected to be low here; only the precision of what is kept
  // is asserted (no confident garbage).
  const PairQuality q = Measure(o, "texture-poor orbit 20 deg");
  if (q.matches > 0) {
    EXPECT_GE(q.within3, 0.8);
  }
}

}  // namespace
}  // namespace densesfm
