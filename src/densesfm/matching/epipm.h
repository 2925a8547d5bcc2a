#pragma once
// EpiPM: training-free dense matcher (docs/DESIGN.md, "Matching"). SIFT + MAGSAC
// give F; every pixel of A carries a plane-induced homography consistent with
// F, x_B ~ H0 q + (w.q) e', optimised by PatchMatch on ZNCC over a 3-level
// pyramid, in both directions, with a two-way check and calibrated certainty.

#include <memory>

#include "densesfm/matching/dense_matcher.h"
#include "densesfm/matching/matching_options.h"
#include "densesfm/matching/sparse_geometry.h"

namespace densesfm {

// Resizes so the longest side is at most max_size (INTER_AREA, never
// upsampling) and both sides are even, so the dense stage's half-resolution
// grid maps exactly onto it.
cv::Mat ResizeForMatching(const cv::Mat& image, int max_size);

class EpiPMMatcher : public DenseMatcher {
 public:
  // cache may be shared between matchers so SIFT runs once per image.
  explicit EpiPMMatcher(MatchingOptions options, std::shared_ptr<FeatureCache> cache = nullptr);

  DenseWarp Match(const MatchImage& a, const MatchImage& b) override;
  float SampleThreshold() const override { return 0.5f; }
  // OpenMP threads inside one pair.
  void set_num_threads(int num_threads) { num_threads_ = num_threads; }
  // false forces the scalar cost kernel (tests, benchmarks); the AVX2/FMA one
  // is used only where the CPU has it.
  void set_simd(bool simd) { simd_ = simd; }

 private:
  MatchingOptions options_;
  std::shared_ptr<FeatureCache> cache_;
  int num_threads_;
  bool simd_ = true;
};

}  // namespace densesfm
