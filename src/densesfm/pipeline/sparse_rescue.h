#pragma once
// Registration of images whose every pair failed two-view verification
// (too few spread-out SIFT inliers for a trusted F: texture-poor views, wide
// baselines), before the track extension. The image's SIFT matches to every
// registered image are lifted to 3D through the model's depth around the
// matched keypoint, pooled over all partners, and one PnP RANSAC gives the
// pose: with known intrinsics a pose needs 3 correspondences instead of F's 7,
// and weak pairs add up. The PnP inliers become points; the Gaussian-splatting
// visibility then gives the image its dense observations, which the
// refinement matches and bundle-adjusts like every other view.

#include <filesystem>
#include <string>
#include <vector>

#include "densesfm/matching/matching_options.h"
#include "densesfm/pipeline/image_list.h"
#include "densesfm/pipeline/initial_sfm.h"
#include "densesfm/scene/reconstruction.h"
#include "densesfm/sfm/depth_lifter.h"

namespace densesfm {

struct SparseRescueOptions {
  DepthLiftOptions lifting;  // A registered image's keypoints to 3D.
  // PnP thresholds in pixels at the matching resolution (scaled to the image).
  double max_error_px = 4.0;
  double max_observation_error_px = 2.0;
  // Raw SIFT matches are mostly wrong on the views that need this, so both
  // guards matter: correct poses gather 20-40 inliers, views of another scene
  // about 10 by chance (docs/BENCHMARKS.md, "Initial SfM").
  int min_num_inliers = 20;
  double min_inlier_ratio = 0.05;
  // Fewer inliers (down to these) are accepted when the model's points, seen
  // from the pose, look like the image: the Pearson correlation of the
  // points' grey values with the blurred image at their projections reaches
  // min_photometric_correlation, and beats the mean correlation with the
  // image shifted by 16 px (at the matching resolution) by
  // min_photometric_contrast; a chance pose scores alike either way. The
  // thresholds lie between the correct poses (correlation at least 0.31,
  // contrast 0.08) and the wrong ones (at most 0.22 and 0.02) measured on the
  // shared scenes (docs/BENCHMARKS.md, "Initial SfM").
  int min_photometric_inliers = 10;
  double min_photometric_inlier_ratio = 0.02;
  double min_photometric_correlation = 0.25;
  double min_photometric_contrast = 0.05;
  int ransac_iterations = 20000;
  void Check() const;
};

struct SparseRescueSummary {
  size_t num_candidates = 0;
  std::vector<std::string> registered;  // "NAME: N inliers of M".
  std::vector<std::string> failed;      // "NAME: reason".
  size_t num_points_added = 0;
  double seconds = 0.0;
  std::string Report() const;
};

// Registers the listed images the model lacks. SIFT settings (and the
// matching resolution) come from `matching`, as in the matching stage.
// Images without intrinsics in the model (see ListMissingImages) fail.
SparseRescueSummary RescueUnregisteredImages(const SparseRescueOptions& options,
                                             const MatchingOptions& matching,
                                             const std::filesystem::path& image_dir,
                                             const std::vector<ListedImage>& images,
                                             Reconstruction* model);

// RescueUnregisteredImages on an unknown-pose initial SfM result (nothing to
// do when every image registered), keeping its summary's registration and
// model counts current. Used by `reconstruct` and `map`.
SparseRescueSummary RescueInitialModel(const SparseRescueOptions& options,
                                       const MatchingOptions& matching,
                                       const std::filesystem::path& image_dir,
                                       const std::vector<ListedImage>& images,
                                       InitialSfmResult* result);

}  // namespace densesfm
