#pragma once
// Options of the dense two-view matching stage (Dense-SfM §3.1, §4.2). Defaults
// follow the paper and the EpiPM matcher (docs/DESIGN.md, "Matching").

#include <string>

namespace densesfm {

// "epipm" (built-in) or "torchscript:PATH" (LibTorch plug-in, PATH.json sidecar).
struct MatcherName {
  enum class Kind { kEpiPM, kTorchScript };
  Kind kind = Kind::kEpiPM;
  std::string path;  // TorchScript module file.
};
// Throws Error for an unknown name or an empty path.
MatcherName ParseMatcherName(const std::string& name);

// "auto", "exhaustive", "retrieval" or "sequential:K" (MatchingOptions::pair_selection).
struct PairSelection {
  enum class Kind { kAuto, kExhaustive, kRetrieval, kSequential };
  Kind kind = Kind::kAuto;
  int sequential_neighbours = 0;  // K of "sequential:K".
};
// Throws Error naming the value and the accepted forms.
PairSelection ParsePairSelection(const std::string& text);

struct MatchingOptions {
  // Dense matcher, see ParseMatcherName.
  std::string matcher = "epipm";
  // Longest side of the matching resolution (~0.5 MP). The dense EpiPM stage
  // runs at half of it; SIFT runs at it.
  int max_image_size = 840;
  // SuperPoint-style NMS radius in matching-resolution pixels (kernel 2r+1);
  // -1 = auto: 4 for images of at least 1 MP, 2 below (paper §4.2).
  int nms_radius = -1;
  // Certainty threshold for sampling; < 0 uses the matcher's SampleThreshold().
  double certainty_threshold = -1.0;
  // 0 = no cap; otherwise the most certain matches of a pair are kept.
  int max_matches_per_pair = 0;
  // Bidirectional check ||p_a - W_ba(W_ab(p_a))|| <= this, in matching px (Eq. 2).
  double mutual_check_px = 3.0;
  // EpiPM: after the epipolar search, move each kept match up to 1.5 dense px
  // across its epipolar line to the best ZNCC, so the matches do not inherit
  // the error of the SIFT fundamental matrix.
  bool refine_off_epipolar = true;
  // Sub-pixel refinement of the sampled matches (subpixel.h) at this longest
  // side, never upsampling; 0 = off.
  int subpixel_max_image_size = 1600;
  // Its Lucas-Kanade window, (2r+1)^2 pixels at that resolution.
  int subpixel_window_radius = 5;
  // A refined window must correlate at least this well (ZNCC), else the match
  // keeps the dense stage's position.
  double subpixel_min_zncc = 0.6;
  // Worker threads (pairs in parallel, OpenMP inside a pair); -1: all cores.
  int num_threads = -1;

  // Sparse geometry (SIFT + MAGSAC) and its failure gates.
  int sift_max_features = 8000;
  double sift_contrast_threshold = 0.02;
  // Weak texture: an image with fewer keypoints than this (or than half the
  // feature cap, if lower) is re-extracted once at the fallback threshold.
  int sift_min_keypoints = 1000;
  double sift_fallback_contrast_threshold = 0.0025;
  double sift_ratio = 0.85;
  double ransac_threshold_px = 1.0;
  int min_inliers = 30;
  double min_inlier_ratio = 0.15;
  // Degeneracy gate: the F inliers' convex hull must cover at least this
  // share of each image (a tight cluster does not constrain F away from it).
  double min_inlier_hull_share = 0.01;
  // Homography mode when H explains more than this share of the F inliers.
  double homography_inlier_share = 0.8;

  // Pose-free coarse seeding (coarse_matcher.h) for pairs SIFT cannot seed:
  // dense SIFT descriptors every coarse_grid_stride matching px on cells whose
  // grey-level standard deviation (0-255) reaches coarse_min_texture, at
  // coarse_rotations in-plane rotations, keypoint size coarse_descriptor_size
  // (a descriptor window of about six times that), matched with coarse_ratio;
  // F by MAGSAC++ at coarse_ransac_threshold_px (grid positions are only
  // stride-accurate), then F again from the dense matches. Off by default:
  // on the texture-poor dino hemisphere it rescues few pairs and some of
  // those get a wrong F (docs/BENCHMARKS.md, "Matching").
  bool coarse_seed = false;
  int coarse_grid_stride = 8;
  double coarse_descriptor_size = 8.0;
  int coarse_rotations = 8;
  double coarse_ratio = 0.9;
  double coarse_ransac_threshold_px = 3.0;
  double coarse_min_texture = 3.0;

  // SIFT-seeded pairs with fewer F inliers than this get F again from their
  // dense matches and a second dense stage seeded by it (0 = never). Off by
  // default: it doubles those pairs' time for no measured precision gain.
  int dense_refit_max_inliers = 0;

  // Pair selection: "auto" is exhaustive up to exhaustive_max_images images,
  // else retrieval; "retrieval" ranks each image's retrieval_shortlist most
  // similar images (VLAD over 1,024 RootSIFT features, matching/retrieval.h)
  // by SIFT F inliers and keeps its pair_top_k best; "sequential:K" pairs
  // each image with the next K in name order (video frames).
  std::string pair_selection = "auto";
  int exhaustive_max_images = 40;
  int pair_top_k = 20;
  int retrieval_shortlist = 40;

  // Resolves nms_radius = -1 for an image of the given pixel count.
  int EffectiveNmsRadius(double original_pixels) const;
  void Check() const;
};

}  // namespace densesfm
