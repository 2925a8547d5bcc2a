// EpiPM against the exact ground truth of the ray-cast synthetic scenes:
// precision of verified matches (within 1 / 3 px) and coverage of covisible
// pixels, on orbit, forward-motion and texture-poor pairs.

#include <algorithm>
#include <array>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include "densesfm/matching/epipm.h"
#include "densesfm/matching/sampling.h"
#include "densesfm/matching/subpixel.h"
#include "densesfm/matching/test_scenes.h"
#include "densesfm/synth/synthetic_scene.h"

namespace densesfm {
namespace {

struct PairQuality {
  size_t matches = 0;
  double within1 = 0, within3 = 0;
  double median_error = 0;  // Of the verified matches onto visible surfaces, px.
  // Covisible cells with certainty >= threshold, A->B and B->A, and the
  // share of those within 3 px.
  double coverage = 0, coverage_ba = 0;
  double coverage_precision3 = 0, coverage_ba_precision3 = 0;
  // Calibration: cells with certainty in [k/10, (k+1)/10), both directions,
  // and how many of them are within 3 px (a cell warped onto a hidden surface
  // or outside the other image counts as wrong).
  std::array<size_t, 10> cert_cells{}, cert_within3{};
  bool ok = false;
};

PairQuality Measure(const SyntheticSceneOptions& scene_options, const char* label,
                    MatchingOptions options = {}, bool subpixel = false) {
  const SyntheticScene scene = GenerateSyntheticScene(scene_options);
  const SyntheticView& va = scene.views()[0];
  const SyntheticView& vb = scene.views()[1];
  options.num_threads = 2;
  EpiPMMatcher matcher(options);
  const DenseWarp warp = matcher.Match({"a", va.image, {}}, {"b", vb.image, {}});
  PairQuality q;
  q.ok = warp.ok();
  if (!warp.ok()) {
    spdlog::info("{}: {}", label, warp.failure);
    return q;
  }
  auto matches = SampleMatches(warp, MakeSamplingOptions(options, warp, matcher.SampleThreshold()));
  if (subpixel) {
    RefineMatchesSubpixel(warp, MakeSubpixelImage(va.image, va.image.size()),
                          MakeSubpixelImage(vb.image, vb.image.size()), SubpixelOptions{},
                          &matches);
  }
  q.matches = matches.size();
  std::vector<double> errors;
  for (const PointMatch& m : matches) {
    const auto gt = scene.Correspondence(va.image_id, vb.image_id, Eigen::Vector2d(m.xa, m.ya));
    // Matches onto hidden surfaces count as wrong.
    const double err = gt ? (*gt - Eigen::Vector2d(m.xb, m.yb)).norm() : 1e9;
    q.within1 += err <= 1.0;
    q.within3 += err <= 3.0;
    if (gt) errors.push_back(err);
  }
  if (!errors.empty()) {
    std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
    q.median_error = errors[errors.size() / 2];
  }
  if (q.matches > 0) {
    q.within1 /= q.matches;
    q.within3 /= q.matches;
  }
  for (int d = 0; d < 2; ++d) {
    const bool ab = d == 0;
    const cv::Size grid = ab ? warp.grid_a : warp.grid_b;
    const cv::Mat& cert = ab ? warp.cert_ab : warp.cert_ba;
    const cv::Mat& w = ab ? warp.warp_ab : warp.warp_ba;
    const image_t from = ab ? va.image_id : vb.image_id, to = ab ? vb.image_id : va.image_id;
    size_t covisible = 0, covered = 0, covered_good = 0;
    for (int j = 0; j < grid.height; ++j) {
      for (int i = 0; i < grid.width; ++i) {
        const cv::Point2d p = ab ? warp.GridToOriginalA(i, j) : warp.GridToOriginalB(i, j);
        const auto gt = scene.Correspondence(from, to, Eigen::Vector2d(p.x, p.y));
        const float c = cert.at<float>(j, i);
        if (c > 0.f) {
          const int bin = std::min(9, static_cast<int>(c * 10.f));
          const cv::Vec2f x = w.at<cv::Vec2f>(j, i);
          ++q.cert_cells[bin];
          q.cert_within3[bin] += gt && (Eigen::Vector2d(x[0], x[1]) - *gt).norm() <= 3.0;
        }
        if (!gt) continue;
        ++covisible;
        if (cert.at<float>(j, i) < matcher.SampleThreshold()) continue;
        ++covered;
        const cv::Vec2f x = w.at<cv::Vec2f>(j, i);
        covered_good += (Eigen::Vector2d(x[0], x[1]) - *gt).norm() <= 3.0;
      }
    }
    (ab ? q.coverage : q.coverage_ba) = covisible ? static_cast<double>(covered) / covisible : 0;
    (ab ? q.coverage_precision3 : q.coverage_ba_precision3) =
        covered ? static_cast<double>(covered_good) / covered : 0;
  }
  spdlog::info(
      "{}: {} verified matches, median error {:.3f} px, {:.1f}% within 1 px, {:.1f}% within 3 px; "
      "coverage "
      "of covisible cells A->B {:.1f}% ({:.1f}% within 3 px), B->A {:.1f}% ({:.1f}%)",
      label, q.matches, q.median_error, 100 * q.within1, 100 * q.within3, 100 * q.coverage,
      100 * q.coverage_precision3, 100 * q.coverage_ba, 100 * q.coverage_ba_precision3);
  return q;
}

TEST(SyntheticAccuracy, TexturedOrbitPair) {
  SyntheticSceneOptions o = test::TwoSyntheticViews();
  o.orbit_arc_degrees = 20;
  const PairQuality q = Measure(o, "orbit 20 deg");
  ASSERT_TRUE(q.ok);
  EXPECT_GT(q.matches, 3000u);
  EXPECT_GE(q.within3, 0.95);
  EXPECT_GE(q.within1, 0.8);
  EXPECT_GE(q.coverage, 0.75);
  EXPECT_GE(q.coverage_ba, 0.75);
  EXPECT_GE(q.coverage_precision3, 0.97);
  EXPECT_GE(q.coverage_ba_precision3, 0.97);
}

TEST(SyntheticAccuracy, TexturedForwardPair) {
  SyntheticSceneOptions o = test::TwoSyntheticViews();
  o.camera_path = SyntheticSceneOptions::CameraPath::kForward;
  o.forward_distance = 1.0;
  const PairQuality q = Measure(o, "forward 1.0");
  ASSERT_TRUE(q.ok);
  EXPECT_GT(q.matches, 3000u);
  EXPECT_GE(q.within3, 0.95);
  EXPECT_GE(q.within1, 0.8);
  // Both directions cover. A->B maps onto the closer, magnified view B, where
  // neighbouring cells land more than 1 px apart; a speckle filter that
  // splits that into single cells drops them all (0.3 % coverage).
  EXPECT_GE(q.coverage, 0.8);
  EXPECT_GE(q.coverage_precision3, 0.97);
  EXPECT_GE(q.coverage_ba, 0.75);
  EXPECT_GE(q.coverage_ba_precision3, 0.97);
}

// The epipolar search keeps matches on the lines of the SIFT F. A loose F (few
// keypoints, a 4 px RANSAC threshold) is off by about a pixel away from its
// inliers, and every dense match inherits that unless it may move across the
// line. Measured: median error 1.05 -> 0.51 px, within 1 px 47.5 -> 72.0 %.
TEST(SyntheticAccuracy, OffEpipolarRefinementRemovesTheSiftFError) {
  SyntheticSceneOptions o = test::TwoSyntheticViews();
  o.orbit_arc_degrees = 20;
  MatchingOptions options;
  options.sift_max_features = 300;
  options.ransac_threshold_px = 4.0;
  options.refine_off_epipolar = false;
  const PairQuality on_line = Measure(o, "orbit 20 deg, loose F, on its lines", options);
  options.refine_off_epipolar = true;
  const PairQuality refined = Measure(o, "orbit 20 deg, loose F, refined across", options);
  ASSERT_TRUE(on_line.ok && refined.ok);
  EXPECT_LT(refined.median_error, 0.7 * on_line.median_error);
  EXPECT_GT(refined.within1, on_line.within1 + 0.1);
  EXPECT_GE(refined.within3, on_line.within3);
}

// The dense stage works at half the matching resolution; Lucas-Kanade at the
// full resolution, in 2-D, sharpens the matches it samples.
TEST(SyntheticAccuracy, SubpixelRefinementSharpensMatches) {
  SyntheticSceneOptions o = test::TwoSyntheticViews();
  o.orbit_arc_degrees = 20;
  const PairQuality dense = Measure(o, "orbit 20 deg, dense stage");
  const PairQuality fine = Measure(o, "orbit 20 deg, sub-pixel refined", {}, true);
  ASSERT_TRUE(dense.ok && fine.ok);
  EXPECT_EQ(fine.matches, dense.matches);
  EXPECT_LT(fine.median_error, 0.7 * dense.median_error);
  EXPECT_GT(fine.within1, dense.within1);
  EXPECT_GE(fine.within3, dense.within3 - 0.002);
}

TEST(SyntheticAccuracy, TexturePoorPairIsReported) {
  SyntheticSceneOptions o = test::TwoSyntheticViews();
  o.orbit_arc_degrees = 20;
  o.texture_contrast = 0.04;
  // SIFT may not find a geometry (then the pair fails cleanly). With the weak-
  // texture SIFT fallback it now does, and about a quarter of the covisible
  // cells are kept; wrong-but-smooth warps on the flat texture survive the
  // gates, so precision is lower than on textured pairs (measured 67-72 % of
  // the verified matches and 70-74 % / 76-81 % of the covered cells within
  // 3 px, depending on the SIFT seed geometry).
  const PairQuality q = Measure(o, "texture-poor orbit 20 deg");
  if (q.matches > 0) {
    EXPECT_GE(q.within3, 0.6);
    EXPECT_GE(q.coverage_precision3, 0.6);
    EXPECT_GE(q.coverage_ba_precision3, 0.65);
  }
}

// Certainty should mean "probability of being within 3 px". Pooled
// over a textured orbit pair, a forward-motion pair and a texture-poor pair,
// measured (table in docs/BENCHMARKS.md): the top decile holds 87 % of the
// cells and 94 % of them are within 3 px, the lowest decile 5 %; the middle
// deciles are over-confident (0.5-0.9 holds 33-60 % correct cells, mostly
// smooth wrong warps on the texture-poor pair). So certainty ranks
// correctness and the top is calibrated, the middle is not yet; these
// assertions pin what holds.
TEST(SyntheticAccuracy, CertaintyRanksCorrectness) {
  std::array<size_t, 10> cells{}, within3{};
  auto add = [&](const PairQuality& q) {
    for (int k = 0; k < 10; ++k) {
      cells[k] += q.cert_cells[k];
      within3[k] += q.cert_within3[k];
    }
  };
  add(Measure(test::TwoSyntheticViews(), "calibration: textured orbit"));
  SyntheticSceneOptions forward = test::TwoSyntheticViews();
  forward.camera_path = SyntheticSceneOptions::CameraPath::kForward;
  forward.forward_distance = 1.0;
  add(Measure(forward, "calibration: forward"));
  SyntheticSceneOptions poor = test::TwoSyntheticViews();
  poor.orbit_arc_degrees = 20;
  poor.texture_contrast = 0.04;
  add(Measure(poor, "calibration: texture-poor"));
  std::string table = "certainty bin | cells | within 3 px\n";
  auto share = [&](int lo, int hi) {  // Bins [lo, hi).
    size_t n = 0, good = 0;
    for (int k = lo; k < hi; ++k) {
      n += cells[k];
      good += within3[k];
    }
    return n ? static_cast<double>(good) / n : 0.0;
  };
  for (int k = 0; k < 10; ++k) {
    table += fmt::format("[{:.1f}, {:.1f}) | {} | {:.3f}\n", k / 10.0, (k + 1) / 10.0, cells[k],
                         share(k, k + 1));
  }
  spdlog::info("certainty calibration (synthetic, pooled):\n{}", table);
  ASSERT_GT(cells[9], 10000u);
  EXPECT_GE(share(9, 10), 0.9);
  EXPECT_LE(share(0, 1), 0.15);
  EXPECT_GT(share(5, 9), share(0, 5));
  EXPECT_GT(share(9, 10), share(5, 9) + 0.2);
}

}  // namespace
}  // namespace densesfm
