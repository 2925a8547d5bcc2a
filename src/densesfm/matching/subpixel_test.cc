// Sub-pixel refinement against the exact homography of a procedural pair: a
// warp with a known bias and noise, matches sampled on both grids.

#include "densesfm/matching/subpixel.h"

#include <algorithm>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "densesfm/matching/test_scenes.h"

namespace densesfm {
namespace {

Eigen::Vector2d Apply(const Eigen::Matrix3d& h, double x, double y) {
  return (h * Eigen::Vector3d(x, y, 1.0)).hnormalized();
}

struct Fixture {
  test::TestPair pair;
  DenseWarp warp;
  std::vector<PointMatch> matches;
  std::vector<bool> a_on_grid;
};

// Warp on a grid of 2x2-pixel cells (EpiPM's half resolution), each entry the
// GT position plus a bias of (0.6, -0.4) px and noise; every 4th cell of each
// grid is sampled.
Fixture MakeFixture(cv::Size size) {
  Fixture f;
  f.pair = test::MakeHomographyPair(size, 7);
  const Eigen::Matrix3d h = f.pair.h_left, h_inv = h.inverse();
  DenseWarp& w = f.warp;
  w.original_a = w.original_b = size;
  w.grid_a = w.grid_b = cv::Size(size.width / 2, size.height / 2);
  std::mt19937 rng(3);
  std::normal_distribution<float> noise(0.f, 0.15f);
  for (int d = 0; d < 2; ++d) {
    cv::Mat warp(w.grid_a, CV_32FC2), cert(w.grid_a, CV_32F, cv::Scalar(1.f));
    for (int j = 0; j < warp.rows; ++j) {
      for (int i = 0; i < warp.cols; ++i) {
        const Eigen::Vector2d p = Apply(d == 0 ? h : h_inv, 2.0 * i + 1.0, 2.0 * j + 1.0);
        warp.at<cv::Vec2f>(j, i) = {static_cast<float>(p.x()) + 0.6f + noise(rng),
                                    static_cast<float>(p.y()) - 0.4f + noise(rng)};
      }
    }
    (d == 0 ? w.warp_ab : w.warp_ba) = warp;
    (d == 0 ? w.cert_ab : w.cert_ba) = cert;
  }
  const cv::Size inner(size.width - 40, size.height - 40);
  for (int d = 0; d < 2; ++d) {
    const cv::Mat& warp = d == 0 ? w.warp_ab : w.warp_ba;
    for (int j = 10; j < w.grid_a.height - 10; j += 4) {
      for (int i = 10; i < w.grid_a.width - 10; i += 4) {
        const cv::Vec2f q = warp.at<cv::Vec2f>(j, i);
        if (q[0] < 20 || q[1] < 20 || q[0] > inner.width || q[1] > inner.height) continue;
        const float gx = 2.f * i + 1.f, gy = 2.f * j + 1.f;
        f.matches.push_back(d == 0 ? PointMatch{gx, gy, q[0], q[1], 1.f}
                                   : PointMatch{q[0], q[1], gx, gy, 1.f});
        f.a_on_grid.push_back(d == 0);
      }
    }
  }
  return f;
}

// Median distance of the off-grid side from its GT position.
double MedianError(const Fixture& f, const std::vector<PointMatch>& matches) {
  const Eigen::Matrix3d h = f.pair.h_left, h_inv = h.inverse();
  std::vector<double> errors;
  for (size_t k = 0; k < matches.size(); ++k) {
    const PointMatch& m = matches[k];
    const Eigen::Vector2d gt = f.a_on_grid[k] ? Apply(h, m.xa, m.ya) : Apply(h_inv, m.xb, m.yb);
    const Eigen::Vector2d got =
        f.a_on_grid[k] ? Eigen::Vector2d(m.xb, m.yb) : Eigen::Vector2d(m.xa, m.ya);
    errors.push_back((gt - got).norm());
  }
  std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
  return errors[errors.size() / 2];
}

TEST(Subpixel, RemovesBiasAndNoiseAndKeepsTheGridSide) {
  const Fixture f = MakeFixture(cv::Size(320, 240));
  ASSERT_GT(f.matches.size(), 300u);
  auto matches = f.matches;
  const SubpixelStats stats =
      RefineMatchesSubpixel(f.warp, MakeSubpixelImage(f.pair.a, f.pair.a.size()),
                            MakeSubpixelImage(f.pair.b, f.pair.b.size()), {}, &matches);
  EXPECT_GE(stats.refined, static_cast<int>(0.9 * matches.size()));
  EXPECT_EQ(stats.refined + stats.kept, static_cast<int>(matches.size()));
  const double before = MedianError(f, f.matches), after = MedianError(f, matches);
  spdlog::info("sub-pixel: {} of {} refined, median error {:.3f} -> {:.3f} px", stats.refined,
               matches.size(), before, after);
  EXPECT_GT(before, 0.6);
  EXPECT_LT(after, 0.08);
  for (size_t k = 0; k < matches.size(); ++k) {
    if (f.a_on_grid[k]) {
      EXPECT_EQ(matches[k].xa, f.matches[k].xa);
      EXPECT_EQ(matches[k].ya, f.matches[k].ya);
    } else {
      EXPECT_EQ(matches[k].xb, f.matches[k].xb);
      EXPECT_EQ(matches[k].yb, f.matches[k].yb);
    }
  }
}

// Refining on images at 0.6x: positions map back to the original pixels.
TEST(Subpixel, RefinesOnDownscaledImagesInOriginalPixels) {
  const cv::Size size(640, 480);
  const Fixture f = MakeFixture(size);
  const cv::Size small(384, 288);
  cv::Mat a, b;
  cv::resize(f.pair.a, a, small, 0, 0, cv::INTER_AREA);
  cv::resize(f.pair.b, b, small, 0, 0, cv::INTER_AREA);
  auto matches = f.matches;
  const SubpixelStats stats = RefineMatchesSubpixel(f.warp, MakeSubpixelImage(a, size),
                                                    MakeSubpixelImage(b, size), {}, &matches);
  EXPECT_GE(stats.refined, static_cast<int>(0.9 * matches.size()));
  EXPECT_LT(MedianError(f, matches), 0.12);
}

// A flat destination has no gradient: every match fails the gates and keeps
// the matcher's position.
TEST(Subpixel, KeepsMatchesWhereTheGatesFail) {
  const Fixture f = MakeFixture(cv::Size(320, 240));
  const cv::Mat flat(f.pair.b.size(), CV_8UC3, cv::Scalar(90, 90, 90));
  auto matches = f.matches;
  const SubpixelStats stats =
      RefineMatchesSubpixel(f.warp, MakeSubpixelImage(f.pair.a, f.pair.a.size()),
                            MakeSubpixelImage(flat, flat.size()), {}, &matches);
  EXPECT_EQ(stats.refined, 0);
  for (size_t k = 0; k < matches.size(); ++k) {
    EXPECT_EQ(matches[k].xa, f.matches[k].xa);
    EXPECT_EQ(matches[k].yb, f.matches[k].yb);
  }
  SubpixelOptions bad;
  bad.window_radius = 0;
  EXPECT_THROW(bad.Check(), std::exception);
}

}  // namespace
}  // namespace densesfm
