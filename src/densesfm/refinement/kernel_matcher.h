#pragma once
// Multi-view kernelized matching of one track (paper §3.3.1, Fig. 4-5) without a
// trained decoder. For each query view a Gaussian process is conditioned on
// the query window's features (inputs) and the encoding of their pixel
// coordinates (targets); its posterior at every candidate reference pixel
// gives where that pixel lands in the query and how certain that is:
//   mean(r) = k_rQ (K_QQ + s2 I)^-1 chi_Q,   var(r) = 1 - k_rQ (K_QQ + s2 I)^-1 k_Qr,
// with k(a, b) = exp((cos(f_a, f_b) - 1) / T), solved by Cholesky (LLT).
// The encoding chi is the (infinite) Fourier feature map of a Gaussian kernel
// on pixel offsets, so the posterior mean is decoded by its inner products
// with the C x C anchor encodings: score_a = sum_j alpha_j exp(-|x_j - a|^2 / 2 s_e^2).

#include <vector>

#include <Eigen/Core>

#include "densesfm/refinement/feature_map.h"

namespace densesfm {

struct KernelMatcherOptions {
  int search_window = 15;    // W: query window side in pixels (odd); paper 15 -> 11.
  int reference_window = 7;  // w: candidate reference positions per side (odd); 7 -> 3.
  int num_anchors = 7;       // C: anchors per side, spread evenly over the query window.
  // Spacing of the GP's training pixels in the query window (coarse stage).
  // 1 uses every pixel (W^2 of them, ~15x slower than 2).
  int query_stride = 2;
  // Fine stage: a second, full-resolution GP on a fine_window^2 patch centred
  // on the coarse estimate, evaluated only at the chosen reference position
  // and decoded over fine_anchors^2 anchors. It recovers the accuracy the
  // coarse stride loses at a fraction of the cost. 0 disables it.
  int fine_window = 7;
  int fine_anchors = 7;
  double kernel_temperature = 0.2;  // T of the release (tau = 5).
  double gp_noise = 0.1;            // sigma_n^2.
  // Bandwidth of the coordinate-encoding kernel in pixels; 0 = anchor spacing.
  double encoding_sigma = 0.0;
  // Anchor scores below this fraction of the best one get zero probability.
  // 0.3 cuts the pull of far anchors toward the window centre.
  double anchor_floor = 0.3;
  // AVX2/FMA build of the GP solve when the CPU has it (results differ from
  // the portable build in the last bits).
  bool use_simd = true;

  double AnchorSpacing() const {
    return static_cast<double>(search_window - 1) / static_cast<double>(num_anchors - 1);
  }
  double FineAnchorSpacing() const {
    return static_cast<double>(fine_window - 1) / static_cast<double>(fine_anchors - 1);
  }
  void Check() const;
};

struct MatchView {
  const FeatureMap* features = nullptr;
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();  // COLMAP pixel convention.
};

struct MultiViewMatch {
  Eigen::Vector2d reference_xy = Eigen::Vector2d::Zero();
  double reference_score = 0.0;  // Sum of query confidences at the chosen position.
  std::vector<Eigen::Vector2d> query_xy;
  std::vector<double> confidence;  // Per query in [0, 1]; 0 = not matched (xy unchanged).
};

// Not thread-safe (it keeps scratch buffers): use one per thread.
class MultiViewKernelMatcher {
 public:
  explicit MultiViewKernelMatcher(const KernelMatcherOptions& options);
  const KernelMatcherOptions& options() const { return options_; }

  // fix_reference keeps the reference keypoint (used once it was moved in an
  // earlier bag of the same track).
  MultiViewMatch Match(const MatchView& reference, const std::vector<MatchView>& queries,
                       bool fix_reference = false);

 private:
  using MatrixXf = Eigen::MatrixXf;
  using VectorXf = Eigen::VectorXf;
  void SamplePatch(const MatchView& view, const std::vector<Eigen::Vector2d>& offsets,
                   MatrixXf* features) const;
  // GP posterior at the test features given training features: per test
  // column the anchor scores, variance and the total weight mass.
  void SolveGp(const MatrixXf& train, const MatrixXf& test, const MatrixXf& anchor_kernel,
               MatrixXf* scores, VectorXf* variance, VectorXf* mass);
  // Floor-thresholded weighted mean of the anchors (offset from the centre);
  // false when no score is positive.
  bool DecodeAnchors(const Eigen::Ref<const VectorXf>& scores,
                     const std::vector<Eigen::Vector2d>& anchors, Eigen::Vector2d* offset) const;

  KernelMatcherOptions options_;
  bool use_avx2_ = false;
  std::vector<Eigen::Vector2d> query_offsets_;      // GP training pixels (n).
  std::vector<Eigen::Vector2d> reference_offsets_;  // Candidates (w^2).
  std::vector<Eigen::Vector2d> anchors_;            // C^2 offsets in the query window.
  MatrixXf anchor_kernel_;  // n x C^2: encoding inner products <chi(x_j), chi(a)>.
  std::vector<Eigen::Vector2d> fine_offsets_, fine_anchors_;
  MatrixXf fine_anchor_kernel_;
  // Scratch.
  MatrixXf reference_features_, query_features_, scores_;
  MatrixXf fine_features_, fine_reference_, fine_scores_;
  VectorXf variance_, mass_;
  std::vector<MatrixXf> query_scores_;
  std::vector<Eigen::VectorXf> query_confidence_;
};

}  // namespace densesfm
