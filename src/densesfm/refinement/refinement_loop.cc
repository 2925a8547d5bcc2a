#include "densesfm/refinement/refinement_loop.h"

#include <algorithm>
#include <chrono>

#include "densesfm/util/error.h"
#include "densesfm/util/logging.h"

namespace densesfm {
namespace {

template <typename T>
T PerIteration(const std::vector<T>& values, int iteration) {
  return values[std::min(static_cast<size_t>(iteration), values.size() - 1)];
}

}  // namespace

BundleAdjustmentOptions IterativeRefinementOptions::DefaultBundleAdjustment() {
  BundleAdjustmentOptions options;
  options.loss = BundleAdjustmentOptions::Loss::kCauchy;
  options.loss_scale = 1.0;
  return options;
}

TrackRefinementOptions IterativeRefinementOptions::RefinementForIteration(int iteration) const {
  TrackRefinementOptions options = refinement;
  options.matcher.search_window = PerIteration(search_windows, iteration);
  options.matcher.reference_window = PerIteration(reference_windows, iteration);
  // Anchors cannot outnumber the pixels of a smaller window.
  options.matcher.num_anchors =
      std::min(options.matcher.num_anchors, options.matcher.search_window);
  options.matcher.query_stride =
      std::min(options.matcher.query_stride, std::max(1, options.matcher.search_window / 2));
  return options;
}

double IterativeRefinementOptions::FilterThresholdForIteration(int iteration) const {
  return PerIteration(filter_max_reproj_errors, iteration);
}

void IterativeRefinementOptions::Check() const {
  DENSESFM_CHECK_OPTION("iterative refinement", num_iterations >= 0);
  DENSESFM_CHECK_OPTION("iterative refinement", !search_windows.empty());
  DENSESFM_CHECK_OPTION("iterative refinement", !reference_windows.empty());
  DENSESFM_CHECK_OPTION("iterative refinement", !filter_max_reproj_errors.empty());
  for (int i = 0; i < std::max(num_iterations, 1); ++i) {
    RefinementForIteration(i).Check();
    DENSESFM_CHECK_OPTION("iterative refinement", FilterThresholdForIteration(i) > 0.0);
  }
  if (run_bundle_adjustment) bundle_adjustment.Check();
}

IterativeRefinementSummary RunIterativeRefinement(const IterativeRefinementOptions& options,
                                                  const ImageLoader& loader,
                                                  Reconstruction* reconstruction,
                                                  const RefinementProgress& progress) {
  options.Check();
  if (reconstruction == nullptr) ThrowError("refinement: no reconstruction given");
  IterativeRefinementSummary summary;
  if (options.num_iterations == 0) return summary;
  const auto start = std::chrono::steady_clock::now();
  const FeatureMapSet maps = ComputeFeatureMaps(options.refinement.features, loader,
                                                *reconstruction, options.refinement.num_threads);
  summary.feature_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  for (int i = 0; i < options.num_iterations; ++i) {
    summary.refinement.push_back(
        RefineTracks(options.RefinementForIteration(i), maps, reconstruction, progress));
    spdlog::info("refinement iteration {}: {}", i + 1, summary.refinement.back().Report());
    if (!options.run_bundle_adjustment) continue;
    BundleAdjustmentOptions ba = options.bundle_adjustment;
    ba.filter_max_reproj_error = options.FilterThresholdForIteration(i);
    summary.bundle_adjustment.push_back(RunBundleAdjustment(ba, reconstruction));
    spdlog::info("refinement iteration {} BA: {}", i + 1,
                 summary.bundle_adjustment.back().Report());
  }
  return summary;
}

}  // namespace densesfm
