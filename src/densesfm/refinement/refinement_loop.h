#pragma once
// The iterative refinement of paper §3.3: num_iterations rounds of
// {multi-view track refinement -> bundle adjustment -> filter}, with the
// release's window schedule (query search 15 -> 11 px, reference movement
// 7 -> 3) and filter thresholds (4 px, then 3 px; the paper says 3 px).

#include <vector>

#include "densesfm/ba/bundle_adjustment.h"
#include "densesfm/refinement/track_refinement.h"

namespace densesfm {

struct IterativeRefinementOptions {
  TrackRefinementOptions refinement;  // Its matcher windows are set per iteration.
  int num_iterations = 2;
  // Per iteration; the last entry is reused when there are more iterations.
  std::vector<int> search_windows = {15, 11};
  std::vector<int> reference_windows = {7, 3};
  std::vector<double> filter_max_reproj_errors = {4.0, 3.0};
  bool run_bundle_adjustment = true;
  // Its filter threshold is replaced by filter_max_reproj_errors[i]. For the
  // triangulation task set refine_poses and the intrinsics flags to false.
  BundleAdjustmentOptions bundle_adjustment = DefaultBundleAdjustment();

  // Robust Cauchy loss at 1 px (the paper's rho), points/poses/focal refined.
  static BundleAdjustmentOptions DefaultBundleAdjustment();
  // Options of iteration i (0-based).
  TrackRefinementOptions RefinementForIteration(int iteration) const;
  double FilterThresholdForIteration(int iteration) const;
  void Check() const;
};

struct IterativeRefinementSummary {
  double feature_seconds = 0.0;
  std::vector<TrackRefinementStats> refinement;          // One per iteration.
  std::vector<BundleAdjustmentSummary> bundle_adjustment;  // Empty without BA.
};

// Feature maps are computed once and reused by every iteration.
IterativeRefinementSummary RunIterativeRefinement(const IterativeRefinementOptions& options,
                                                  const ImageLoader& loader,
                                                  Reconstruction* reconstruction,
                                                  const RefinementProgress& progress = {});

}  // namespace densesfm
