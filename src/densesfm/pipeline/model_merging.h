#pragma once
// Joins the separate models COLMAP's mapper returns when the view graph falls
// apart: on texture-poor or wide-baseline sets the pairs between two groups of
// views fail the SIFT gate, each group maps on its own, and all but the
// largest would be lost. Each model is rigid, so the weak evidence of every
// pair between two models pools into one similarity transform: SIFT matches
// between their images are lifted to 3D through each model's depth (one 3D-3D
// correspondence per match), images both models hold give correspondences at
// their observations, and RANSAC over transforms drawn from one image pair at
// a time, scored by reprojection into both images of every correspondence,
// finds the transform (docs/DESIGN.md, "Model merging"). The merged model
// then flows through triangulation, bundle adjustment and pose-guided
// matching like a single one.

#include <filesystem>
#include <string>
#include <vector>

#include "densesfm/matching/match_store.h"
#include "densesfm/matching/matching_options.h"
#include "densesfm/scene/reconstruction.h"
#include "densesfm/scene/rigid3.h"
#include "densesfm/sfm/depth_lifter.h"

namespace densesfm {

struct ModelMergingOptions {
  bool enabled = true;
  DepthLiftOptions lifting;  // Each model's keypoints to 3D.
  // A correspondence supports a transform when it reprojects within this
  // many pixels (at the matching resolution) in both of its images, at a
  // depth within max_depth_error (relative) of the point lifted there.
  double max_error_px = 4.0;
  double max_depth_error = 0.02;
  // Acceptance: this many supporting correspondences, spread over at least
  // min_supporting_pairs image pairs with three or more each.
  int min_inliers = 30;
  int min_supporting_pairs = 2;
  int ransac_iterations = 20000;
  // Image pairs between two models matched at most; beyond it, each image
  // of the smaller model is matched with its max_partners most similar
  // images of the other (VLAD over the SIFT descriptors).
  int max_pairs = 2000;
  int max_partners = 20;
  void Check() const;
};

struct ModelMergingSummary {
  size_t num_models = 0;            // Models besides the main one.
  std::vector<std::string> merged;  // "N images: K inliers over P pairs".
  std::vector<std::string> failed;  // "N images: reason".
  size_t num_images_added = 0;
  double seconds = 0.0;
  std::string Report() const;
};

// The similarity taking `other`'s frame into `main`'s, from 3D-3D
// correspondences (main point, other point) and the images they come from;
// exposed for tests.
struct MergeCorrespondence {
  image_t main_image = kInvalidImageId, other_image = kInvalidImageId;
  Eigen::Vector2d main_xy, other_xy;  // Original pixels.
  Eigen::Vector3d main_xyz, other_xyz;
};
struct MergeTransform {
  Sim3d main_from_other;
  std::vector<size_t> inliers;
  int num_supporting_pairs = 0;
  std::string failure;  // Empty when accepted.
  bool ok() const { return failure.empty(); }
};
MergeTransform EstimateMergeTransform(const ModelMergingOptions& options,
                                      const Reconstruction& main, const Reconstruction& other,
                                      const std::vector<MergeCorrespondence>& correspondences,
                                      double pixel_scale);

// Adds `other` (in its own frame) to `main` through main_from_other: its
// images `main` lacks, with their poses, and its points with their tracks.
// Images in both keep main's pose; cameras main lacks are added.
void AddTransformedModel(const Reconstruction& other, const Sim3d& main_from_other,
                         Reconstruction* main);

// Merges every model of `others` it can into `main`, largest first, passing
// over the rest again after each merge. SIFT settings and the matching
// resolution come from `matching`. links (optional) receives the supporting
// SIFT matches between images of different models, per image pair in
// original pixels, so triangulation and bundle adjustment tie the models
// together.
ModelMergingSummary MergeModels(const ModelMergingOptions& options, const MatchingOptions& matching,
                                const std::filesystem::path& image_dir,
                                std::vector<Reconstruction> others, Reconstruction* main,
                                std::vector<PairMatches>* links = nullptr);

}  // namespace densesfm
