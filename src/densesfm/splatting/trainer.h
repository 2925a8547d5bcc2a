#pragma once
// Trains the Gaussians of the track-extension stage (paper §3.2, FSGS recipe).
// The SfM block is fixed; the trainable block starts as standard 3DGS
// Gaussians at the SfM points (the paper leaves this open; it is what FSGS
// does with its SfM input, so the recipe's thresholds apply unchanged).
//
// The default schedule is 200 iterations: the visibility that extends tracks
// comes almost entirely from the fixed SfM Gaussians, and the paper's 6,000
// iterations (supplementary §B.1: densification 1,500-5,000 every 500, SH
// degree every 500, opacity reset from 2,001) add the same observations at
// the same pose accuracy in 30× the time (docs/BENCHMARKS.md, "Track
// extension"). That schedule is the `paper` preset.

#include <functional>
#include <vector>

#include <opencv2/core.hpp>

#include "densesfm/scene/reconstruction.h"
#include "densesfm/splatting/gaussians.h"
#include "densesfm/splatting/rasterizer.h"

namespace densesfm {

struct GaussianTrainerOptions {
  int num_iterations = 200;
  double resolution_scale = 0.5;  // Training images are resized by this factor ...
  // ... and further so that their longest side is at most this (0: no cap).
  // Training cost grows with the pixels while visibility runs at full
  // resolution anyway, so a small training size costs few added observations
  // (docs/BENCHMARKS.md, "Track extension").
  int max_image_size = 560;
  int max_sh_degree = 1;        // 0 or 1.
  int sh_degree_interval = 50;  // Active degree += 1 every this many iterations.
  double lambda_dssim = 0.2;
  // Adam learning rates (FSGS); position ones are multiplied by the extent.
  double position_lr_init = 1.6e-4;
  double position_lr_final = 1.6e-6;
  int position_lr_max_steps = 200;
  double sh_dc_lr = 2.5e-3;
  double sh_rest_lr = 1.25e-4;
  double opacity_lr = 0.05;
  double scaling_lr = 0.005;
  double rotation_lr = 0.001;
  double adam_beta1 = 0.9;
  double adam_beta2 = 0.999;
  double adam_epsilon = 1e-15;
  double init_opacity = 0.1;
  // Densification at iterations densify_from, +interval, ..., <= densify_until.
  int densify_from = 50;
  int densify_until = 170;
  int densify_interval = 20;
  double densify_grad_threshold = 5e-4;  // Mean NDC gradient norm.
  double percent_dense = 0.01;           // Clone if max scale <= this * extent, else split.
  double split_knn_threshold = 10.0;     // Also split: mean 3-NN sq. dist > this * extent ...
  // ... and max scale > extent (FSGS).
  bool proximity_unpooling = true;
  int proximity_until = 170;               // Unpool at densification steps up to here.
  double proximity_dist_threshold = 5.0;   // Source: mean 3-NN sq. dist > this * extent ...
  double proximity_scale_threshold = 1.0;  // ... and max scale > this * extent.
  bool proximity_literal_pairing = false;  // FSGS's mismatched source/neighbour rows.
  double prune_opacity = 0.005;
  int prune_from = 500;
  int opacity_reset_start = 101;  // Then every opacity_reset_interval.
  int opacity_reset_interval = 3000;
  double opacity_reset_value = 0.05;
  // Cap on all Gaussians (fixed included) for densification; it also limits
  // the trainable set at the start (to at least a quarter of the SfM points).
  size_t max_gaussians = 400000;
  bool white_background = false;
  bool deterministic = false;  // Static tile schedule; results match for any thread count anyway.
  uint64_t seed = 0;

  void Check() const;
};

// One training image: BGR 8-bit (as OpenCV reads it) at the camera's size.
struct TrainingImage {
  image_t image_id = kInvalidImageId;
  cv::Mat image;
};

struct TrainingTimings {  // Accumulated milliseconds.
  double forward = 0, backward = 0, loss = 0, adam = 0, densify = 0;
  int iterations = 0;
};

class GaussianTrainer {
 public:
  GaussianTrainer(const Reconstruction& reconstruction, const std::vector<TrainingImage>& images,
                  const GaussianTrainerOptions& options);

  // Runs the remaining iterations; progress(iteration, loss, num_gaussians).
  void Train(const std::function<void(int, double, size_t)>& progress = {});
  // One iteration (1-based); returns the loss.
  double Step(int iteration);

  const Gaussians& gaussians() const { return gaussians_; }
  Gaussians& mutable_gaussians() { return gaussians_; }
  const SfmGaussianInfo& sfm_info() const { return sfm_info_; }
  double extent() const { return extent_; }
  const TrainingTimings& timings() const { return timings_; }
  int iteration() const { return iteration_; }

  // Densification and opacity reset (exposed for tests).
  void DensifyAndPrune(int iteration);
  void ResetOpacity();

 private:
  struct View {
    image_t image_id;
    RenderCamera<float> camera;
    std::vector<float> target;  // H*W*3 RGB in [0, 1].
  };
  void ResizeState(const std::vector<char>& keep_trainable, size_t num_appended);

  GaussianTrainerOptions options_;
  Gaussians gaussians_;
  SfmGaussianInfo sfm_info_;
  std::vector<View> views_;
  double extent_ = 1.0;
  GaussianGradients<float> grads_, adam_m_, adam_v_;
  // Per-step buffers kept between steps: reallocating them every iteration
  // cost page faults and zero-fills worth ~20 % of a step.
  RenderResult<float> render_;
  std::vector<float> d_color_, mean2d_;
  std::vector<float> grad_accum_;  // Sum of per-view NDC mean-gradient norms.
  std::vector<int> grad_count_;
  std::vector<size_t> view_order_;
  size_t view_cursor_ = 0;
  uint64_t rng_state_;
  int iteration_ = 0;
  int adam_step_ = 0;
  TrainingTimings timings_;
};

}  // namespace densesfm
