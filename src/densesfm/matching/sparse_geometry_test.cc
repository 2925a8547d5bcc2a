// Sparse two-view geometry: the weak-texture SIFT fallback and the gates,
// checked against exact ground truth (ray-cast scene, synthetic pairs).

#include "densesfm/matching/sparse_geometry.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "densesfm/matching/descriptor_dots.h"
#include "densesfm/matching/test_scenes.h"
#include "densesfm/synth/synthetic_scene.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

double SymmetricEpipolarDistance(const Eigen::Matrix3d& F, const Eigen::Vector2d& xa,
                                 const Eigen::Vector2d& xb) {
  const Eigen::Vector3d a = xa.homogeneous(), b = xb.homogeneous();
  const Eigen::Vector3d la = F * a, lb = F.transpose() * b;
  const double r = std::abs(b.dot(la));
  return 0.5 * (r / la.head<2>().norm() + r / lb.head<2>().norm());
}

double Median(std::vector<double> v) {
  if (v.empty()) return 1e9;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// The texture-poor orbit pair of synthetic_accuracy_test (4 % contrast):
// without the weak-texture fallback it fails with 14 SIFT matches.
SyntheticScene TexturePoorScene() {
  SyntheticSceneOptions o = test::TwoSyntheticViews();
  o.orbit_arc_degrees = 20;
  o.texture_contrast = 0.04;
  return GenerateSyntheticScene(o);
}

TEST(SparseGeometry, WeaklyTexturedPairRecoversTheCorrectF) {
  const SyntheticScene scene = TexturePoorScene();
  const SyntheticView& va = scene.views()[0];
  const SyntheticView& vb = scene.views()[1];

  MatchingOptions before;
  before.sift_min_keypoints = 0;  // No weak-texture fallback.
  const SiftFeatures fa0 = ExtractSiftFeatures(va.image, before);
  const SiftFeatures fb0 = ExtractSiftFeatures(vb.image, before);
  EXPECT_FALSE(EstimateTwoViewGeometry(fa0, fb0, before).ok());

  const MatchingOptions options;
  const SiftFeatures fa = ExtractSiftFeatures(va.image, options);
  const SiftFeatures fb = ExtractSiftFeatures(vb.image, options);
  EXPECT_EQ(fa.contrast_threshold, options.sift_fallback_contrast_threshold);
  EXPECT_GT(fa.xy.size(), 3 * fa0.xy.size());
  const TwoViewGeometry g = EstimateTwoViewGeometry(fa, fb, options);
  ASSERT_TRUE(g.ok()) << g.failure;
  EXPECT_GE(g.num_inliers, options.min_inliers);
  EXPECT_GT(g.hull_share, 0.05);

  // The inliers are true correspondences...
  std::vector<double> inlier_err;
  for (size_t k = 0; k < g.inliers_a.size(); ++k) {
    const auto gt = scene.Correspondence(va.image_id, vb.image_id, g.inliers_a[k]);
    inlier_err.push_back(gt ? (*gt - g.inliers_b[k]).norm() : 1e9);
  }
  EXPECT_LT(Median(inlier_err), 1.0);
  // ...and F holds over the whole covisible scene, not only at them.
  std::vector<double> epi;
  for (double y = 10; y < va.image.rows; y += 20) {
    for (double x = 10; x < va.image.cols; x += 20) {
      const auto gt = scene.Correspondence(va.image_id, vb.image_id, Eigen::Vector2d(x, y));
      if (gt) epi.push_back(SymmetricEpipolarDistance(g.F, Eigen::Vector2d(x, y), *gt));
    }
  }
  ASSERT_GT(epi.size(), 100u);
  std::sort(epi.begin(), epi.end());
  // Measured: median 0.84 px, 75th percentile 2.2 px (the flat texture
  // leaves SIFT positions noisy, so F is looser at the image borders).
  EXPECT_LT(epi[epi.size() / 2], 1.0);
  EXPECT_LT(epi[epi.size() * 3 / 4], 3.0);
}

TEST(SparseGeometry, TexturedImagesKeepTheDefaultThreshold) {
  const test::TestPair pair = test::MakeCornerPair(cv::Size(480, 360), 5);
  const MatchingOptions options;
  const SiftFeatures fa = ExtractSiftFeatures(pair.a, options);
  EXPECT_EQ(fa.contrast_threshold, options.sift_contrast_threshold);
  EXPECT_GE(static_cast<int>(fa.xy.size()), options.sift_min_keypoints);
  const SiftFeatures fb = ExtractSiftFeatures(pair.b, options);
  const TwoViewGeometry g = EstimateTwoViewGeometry(fa, fb, options);
  ASSERT_TRUE(g.ok()) << g.failure;
  std::vector<double> err;
  for (size_t k = 0; k < g.inliers_a.size(); ++k) {
    err.push_back((pair.Gt(g.inliers_a[k]) - g.inliers_b[k]).norm());
  }
  EXPECT_LT(Median(err), 0.5);
}

TEST(SparseGeometry, ClusteredInliersAreDegenerate) {
  // Texture only in a 40x40 patch across the corner of the two-plane pair
  // (not planar, so F is estimable): every inlier lies inside it, which fixes
  // F nowhere else in the image.
  const cv::Size size(480, 360);
  const test::TestPair pair = test::MakeCornerPair(size, 3);
  const cv::Rect patch(220, 160, 40, 40);
  std::vector<cv::Point2f> corners;
  for (const cv::Point& c : {patch.tl(), patch.br(), cv::Point(patch.x, patch.br().y),
                             cv::Point(patch.br().x, patch.y)}) {
    const Eigen::Vector2d x = pair.Gt(Eigen::Vector2d(c.x, c.y));
    corners.emplace_back(static_cast<float>(x.x()), static_cast<float>(x.y()));
  }
  const cv::Rect patch_b = cv::boundingRect(corners);
  cv::Mat a(size, CV_8UC3, cv::Scalar(128, 128, 128)), b = a.clone();
  pair.a(patch).copyTo(a(patch));
  pair.b(patch_b).copyTo(b(patch_b));
  MatchingOptions options;
  options.min_inliers = 8;  // Only the spread gate is under test.
  const SiftFeatures fa = ExtractSiftFeatures(a, options);
  const SiftFeatures fb = ExtractSiftFeatures(b, options);
  const TwoViewGeometry g = EstimateTwoViewGeometry(fa, fb, options);
  ASSERT_FALSE(g.ok());
  EXPECT_NE(g.failure.find("degenerate"), std::string::npos) << g.failure;
  EXPECT_GE(g.num_inliers, 8);
  EXPECT_LT(g.hull_share, options.min_inlier_hull_share);
  // The same features pass once the gate is off: it is the spread that fails.
  options.min_inlier_hull_share = 0;
  EXPECT_TRUE(EstimateTwoViewGeometry(fa, fb, options).ok());
}

// Random unit rows (RootSIFT descriptors have unit L2 norm).
cv::Mat RandomUnitRows(int rows, uint64_t seed) {
  cv::Mat d(rows, 128, CV_32F);
  cv::RNG rng(seed);
  rng.fill(d, cv::RNG::UNIFORM, 0.f, 1.f);
  for (int r = 0; r < rows; ++r) cv::normalize(d.row(r), d.row(r));
  return d;
}

TEST(SparseGeometry, SiftMatchingEqualsBruteForceAcrossBlocks) {
  // Sizes that span several of the dot-product blocks, with partial last blocks.
  SiftFeatures a, b;
  a.descriptors = RandomUnitRows(1100, 1);
  b.descriptors = RandomUnitRows(1300, 2);
  // Plant near-duplicates so that some pairs pass the ratio test.
  for (int i = 0; i < 1100; i += 7) {
    cv::Mat row = b.descriptors.row((i * 13) % 1300);
    a.descriptors.row(i).copyTo(row);
    row.at<float>(0) += 0.01f;
    cv::normalize(row, row);
  }
  const double ratio = 0.8;
  std::vector<std::pair<int, int>> expected;
  const cv::Mat dots = a.descriptors * b.descriptors.t();
  for (int i = 0; i < dots.rows; ++i) {
    cv::Point best;
    double d1 = 0;
    cv::minMaxLoc(dots.row(i), nullptr, &d1, nullptr, &best);
    cv::Mat rest = dots.row(i).clone();
    rest.at<float>(best.x) = -2.f;
    double d2 = 0;
    cv::minMaxLoc(rest, nullptr, &d2);
    cv::Point best_in_column;
    cv::minMaxLoc(dots.col(best.x), nullptr, nullptr, nullptr, &best_in_column);
    if (best_in_column.y != i) continue;
    if (2 - 2 * d1 > ratio * ratio * (2 - 2 * d2)) continue;
    expected.emplace_back(i, best.x);
  }
  ASSERT_GE(expected.size(), 100u);
  EXPECT_EQ(MatchSiftFeatures(a, b, ratio), expected);
}

TEST(SparseGeometry, PortableAndAvx2DotProductsAgree) {
  const cv::Mat a = RandomUnitRows(37, 3), b = RandomUnitRows(53, 4);
  const cv::Mat expected = a * b.t();
  std::vector<decltype(&descriptor_dots::DotsPortable)> builds = {&descriptor_dots::DotsPortable};
  if (descriptor_dots::Avx2Available()) builds.push_back(&descriptor_dots::DotsAvx2);
  for (auto* dots : builds) {
    std::vector<float> out(37 * 53, -5.f);
    dots(a.ptr<float>(), 37, b.ptr<float>(), 53, 128, out.data());
    for (int i = 0; i < 37; ++i) {
      for (int j = 0; j < 53; ++j) EXPECT_NEAR(out[i * 53 + j], expected.at<float>(i, j), 1e-5f);
    }
  }
}

TEST(SparseGeometry, OptionsAreChecked) {
  MatchingOptions options;
  options.sift_fallback_contrast_threshold = 0;
  EXPECT_THROW(options.Check(), Error);
  options = MatchingOptions();
  options.min_inlier_hull_share = 1.0;
  EXPECT_THROW(options.Check(), Error);
  options = MatchingOptions();
  options.sift_min_keypoints = -1;
  EXPECT_THROW(options.Check(), Error);
  EXPECT_NO_THROW(MatchingOptions().Check());
}

}  // namespace
}  // namespace densesfm
