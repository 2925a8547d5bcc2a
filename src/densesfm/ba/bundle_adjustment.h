#pragma once
// Bundle adjustment of a Reconstruction with Ceres (paper §3.3.2):
//   E = sum_j sum_{i in track(j)} rho(|| pi(cam_from_world_i * X_j, C_i) - x_ij ||^2)
// over poses (unit quaternion + translation), camera intrinsics and points,
// followed by rejection of observations over eps_f = 3 px.

#include <set>
#include <string>

#include "densesfm/scene/reconstruction.h"

namespace densesfm {

struct BundleAdjustmentOptions {
  enum class Loss { kTrivial, kCauchy, kHuber, kSoftL1 };

  // COLMAP's global BA uses the trivial loss; the paper's rho is robust, so
  // Cauchy at ~1 px is the suggested choice for the refinement loop.
  Loss loss = Loss::kTrivial;
  double loss_scale = 1.0;  // Pixels: residual norm where the robust loss bends.

  // Models with separate fx and fy have them scaled together (fy / fx fixed)
  // unless refine_aspect_ratio is set.
  bool refine_focal_length = true;
  // With refine_focal_length, fx and fy of models that have both are refined
  // independently.
  bool refine_aspect_ratio = false;
  bool refine_principal_point = false;
  // With refine_principal_point: a Gaussian prior of this standard deviation
  // (pixels) toward the image centre, one residual per camera (0: none). Dense
  // tracks over wide fields of view determine the principal point and outweigh
  // it; with narrow ones (rotation and principal point trade off) it holds the
  // point near the centre instead of letting it wander.
  double principal_point_prior_px = 0.0;
  bool refine_extra_params = true;
  bool refine_poses = true;
  bool refine_points = true;
  std::set<image_t> constant_image_ids;    // Poses held fixed.
  std::set<point3D_t> constant_point_ids;  // Points held fixed.

  int max_num_iterations = 100;
  double function_tolerance = 1e-6;
  double gradient_tolerance = 1e-10;
  double parameter_tolerance = 1e-8;
  int num_threads = -1;  // -1: all hardware threads.
  // Cap on the threads of DENSE_SCHUR solves (few cameras; 0: no cap). Ceres
  // 2.1's Schur eliminator locks one cell of the reduced camera matrix per
  // pair of camera blocks of each point, and with few cameras the threads
  // fight over the same cells: one thread is faster than two on every
  // measured problem (docs/BENCHMARKS.md, "Refinement").
  int dense_schur_max_threads = 1;

  // After the solve, observations with a larger reprojection error are
  // removed (paper's eps_f); <= 0 disables the filter.
  double filter_max_reproj_error = 3.0;
  // Points with shorter tracks are left out of the problem (and removed by
  // the filter).
  int min_track_length = 2;

  // Ceres holds about 1 KB per observation (Jacobian, residual and cost
  // blocks), so larger problems are split to bound memory: with fixed cameras
  // points are solved in independent chunks of this size (exact); otherwise
  // cameras and an evenly spread subset of the points of about this many
  // observations are adjusted jointly, then every other point is solved
  // against those cameras. 0: one problem whatever its size. 2.5 M keeps
  // every shared scene in one problem (fountain-P11 after extension: 2.05 M).
  size_t max_problem_observations = 2500000;
  // A split solve moves the cameras for a subset of the points only, and the
  // other points may then fit them worse than before. When its total robust
  // cost ends more than this fraction above the cost it started from, the
  // cameras, poses and points are put back as they were. 1 % lies above the
  // rise a sound split shows and far below a diverging one's
  // (docs/BENCHMARKS.md, "Scale").
  double max_split_cost_increase = 0.01;

  bool print_progress = false;  // Ceres per-iteration log to stdout.

  // True when poses or any intrinsic parameter are refined.
  bool AdjustsCameras() const;
  // Hold every intrinsic parameter fixed; FixCameras: intrinsics and poses.
  void FixIntrinsics();
  void FixCameras();
  void Check() const;
};

struct FilterSummary {
  size_t num_observations_removed = 0;  // Including those of deleted points.
  size_t num_points_removed = 0;
};

struct BundleAdjustmentSummary {
  size_t num_images = 0;          // Images with at least one residual.
  size_t num_points = 0;          // Points in the problem.
  size_t num_residuals = 0;       // Observations in the problem.
  size_t num_skipped_behind = 0;  // Observations left out: point behind the camera.
  double initial_cost = 0.0;      // Ceres cost (0.5 * sum of rho).
  double final_cost = 0.0;
  double initial_mean_reproj_error = 0.0;  // Pixels, over the problem's observations.
  double final_mean_reproj_error = 0.0;    // Pixels, before filtering.
  int num_iterations = 0;
  double solve_seconds = 0.0;
  double total_seconds = 0.0;
  std::string linear_solver;
  std::string termination;  // Ceres termination type and message.
  bool converged = false;   // Ceres reported CONVERGENCE.
  // Gauge chosen when no or one image was constant (kInvalidImageId when
  // unused): the pose of gauge_image_id1 is fixed, and translation
  // coordinate gauge_translation_coord of gauge_image_id2.
  image_t gauge_image_id1 = kInvalidImageId;
  image_t gauge_image_id2 = kInvalidImageId;
  int gauge_translation_coord = -1;
  // Set when the problem was split (see max_problem_observations): points
  // adjusted with the cameras, and points-only problems solved after them.
  // Costs, residuals and solve time then sum over all problems.
  size_t num_joint_points = 0;
  int num_point_problems = 0;
  double points_only_seconds = 0.0;  // Part of solve_seconds.
  // The split solve raised the cost beyond max_split_cost_increase and was
  // undone: the model is as it was before, final_cost is the cost it rose to.
  bool split_undone = false;
  FilterSummary filter;

  std::string Report() const;  // One line for the log.
};

// Refines `reconstruction` in place, then filters observations (see
// FilterObservations) when options.filter_max_reproj_error > 0 and updates
// every point's mean error. Throws Error for invalid options or models.
BundleAdjustmentSummary RunBundleAdjustment(const BundleAdjustmentOptions& options,
                                            Reconstruction* reconstruction);

// Drops observations with reprojection error > max_reproj_error_px or behind
// the camera, then deletes points with fewer than max(2, min_track_length)
// observations.
FilterSummary FilterObservations(Reconstruction* reconstruction, double max_reproj_error_px,
                                 int min_track_length = 2);

}  // namespace densesfm
