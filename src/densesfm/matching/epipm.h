#pragma once
// EpiPM: training-free dense matcher (docs/DESIGN.md, "Matching"). SIFT + MAGSAC
// give F; every pixel of A carries a plane-induced homography consistent with
// F, x_B ~ H0 q + (w.q) e', optimised by PatchMatch on ZNCC over a 3-level
// pyramid, in both directions, with a two-way check and calibrated certainty.

#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "densesfm/matching/coarse_matcher.h"
#include "densesfm/matching/dense_matcher.h"
#include "densesfm/matching/matching_options.h"
#include "densesfm/matching/sparse_geometry.h"

namespace densesfm {

// Resizes so the longest side is at most max_size (INTER_AREA, never
// upsampling) and both sides are even, so the dense stage's half-resolution
// grid maps exactly onto it.
cv::Mat ResizeForMatching(const cv::Mat& image, int max_size);

// Two-view geometry known from elsewhere (a model's poses), in the ORIGINAL
// pixels of the pair's images (COLMAP convention): x_b^T F x_a = 0, and
// correspondences consistent with F (projections of the model's points) that
// fix the dominant plane and the parallax range of the dense search.
struct KnownPairGeometry {
  Eigen::Matrix3d F = Eigen::Matrix3d::Zero();
  std::vector<Eigen::Vector2d> points_a, points_b;
};
// Keyed by (name_a, name_b) in the order the pair is matched.
using KnownPairGeometries = std::map<std::pair<std::string, std::string>, KnownPairGeometry>;

class EpiPMMatcher : public DenseMatcher {
 public:
  // The caches may be shared between matchers so features are extracted once
  // per image.
  explicit EpiPMMatcher(MatchingOptions options, std::shared_ptr<FeatureCache> cache = nullptr,
                        std::shared_ptr<GridFeatureCache> grid_cache = nullptr);

  DenseWarp Match(const MatchImage& a, const MatchImage& b) override;
  float SampleThreshold() const override { return 0.5f; }
  // OpenMP threads inside one pair.
  void set_num_threads(int num_threads) { num_threads_ = num_threads; }
  // false forces the scalar cost kernel (tests, benchmarks); the AVX2/FMA one
  // is used only where the CPU has it.
  void set_simd(bool simd) { simd_ = simd; }
  // Pairs found here skip SIFT and seed the dense stage with the given
  // geometry (pose-guided matching); the others are matched as usual.
  void set_known_geometries(std::shared_ptr<const KnownPairGeometries> known) {
    known_ = std::move(known);
  }

 private:
  // The plane-parameterised search of both directions seeded by `geometry`
  // (matching px), the two-way check and certainty; "" or the failure.
  std::string DenseStage(const TwoViewGeometry& geometry, const cv::Mat& ma, const cv::Mat& mb,
                         DenseWarp* result) const;
  // F again from the dense stage's certain matches, then the dense stage
  // seeded by it; a result whose matches give no F fails.
  void RefitAndRematch(const cv::Mat& ma, const cv::Mat& mb, DenseWarp* result) const;
  // F from the certain cells of a dense result, at ransac_threshold_px.
  TwoViewGeometry GeometryFromWarp(const DenseWarp& warp, cv::Size size_a, cv::Size size_b) const;

  // The dense stage seeded by a known geometry, converted to matching pixels.
  void MatchKnownGeometry(const KnownPairGeometry& known, const cv::Mat& ma, const cv::Mat& mb,
                          DenseWarp* result) const;

  MatchingOptions options_;
  std::shared_ptr<const KnownPairGeometries> known_;
  std::shared_ptr<FeatureCache> cache_;
  std::shared_ptr<GridFeatureCache> grid_cache_;
  int num_threads_;
  bool simd_ = true;
};

}  // namespace densesfm
