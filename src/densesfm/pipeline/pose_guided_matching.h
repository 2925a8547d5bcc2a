#pragma once
// Pose-guided matching (docs/DESIGN.md, "Pose-guided matching"): once the
// initial SfM has poses, every pair of registered images whose views overlap
// but whose SIFT matches could not seed EpiPM (too few F inliers: weak
// texture, wide baselines) is matched densely along the model's epipolar
// lines, with the model's points fixing the search's plane and parallax
// range. The new matches join the raw matches, which are triangulated and
// bundle-adjusted again, so these pairs constrain the poses from then on.

#include <filesystem>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "densesfm/matching/epipm.h"
#include "densesfm/matching/match_store.h"
#include "densesfm/matching/matching_options.h"
#include "densesfm/pipeline/initial_sfm.h"
#include "densesfm/scene/reconstruction.h"

namespace densesfm {

struct PoseGuidedMatchingOptions {
  bool enabled = true;
  // A pair overlaps when at least min_shared_fraction of either image's
  // (sampled) points project into the other image in front of it, seen by
  // both cameras from directions at most max_ray_angle_deg apart, and at
  // least min_shared_points of all sampled points do.
  double min_shared_fraction = 0.2;
  int min_shared_points = 50;
  double max_ray_angle_deg = 60.0;
  // Points sampled per image for the overlap test; the shared ones seed the
  // dense search.
  int max_points_per_image = 2000;
  // An image gets new pairs only while it has fewer than this many matched
  // partners (the pairs with matches and those added here), the most
  // overlapping first, so the step grows with the images rather than with
  // all overlapping pairs of a large set (the retrieval's partners per image,
  // MatchingOptions::retrieval_top_k, by default). 0: no limit.
  int max_partners_per_image = 20;
  // Bundle adjustment + filter rounds after the new pairs are triangulated
  // (0: as many as the initial SfM's ba_rounds).
  int ba_rounds = 0;
  void Check() const;
};

struct PoseGuidedPair {
  std::string name_a, name_b;  // name_a < name_b.
  KnownPairGeometry geometry;  // From the model, in original pixels.
  double shared_fraction = 0;  // The smaller of the two images' shares.
};

// Pairs of registered images that overlap and are not in `matched` (pairs,
// names in either order, that already have matches), with the geometry the
// model gives them, within max_partners_per_image. Sorted by names.
std::vector<PoseGuidedPair> SelectPoseGuidedPairs(
    const PoseGuidedMatchingOptions& options, const Reconstruction& model,
    const std::set<std::pair<std::string, std::string>>& matched);

struct PoseGuidedSummary {
  size_t num_candidates = 0;  // Overlapping pairs without matches.
  size_t num_matched = 0;     // Of them, pairs the dense stage verified.
  size_t num_matches = 0;
  std::string skipped;  // Why the step did not run, if it did not.
  double seconds = 0.0;
  std::string Report() const;
};

// Matches the pose-guided pairs of result's model with EpiPM into a match
// store under work_dir, then retriangulates `matches` plus the new pairs into
// the model (RetriangulateInitialModel). A learned matcher skips the step.
PoseGuidedSummary MatchPoseGuidedPairs(const PoseGuidedMatchingOptions& options,
                                       const MatchingOptions& matching,
                                       const InitialSfmOptions& sfm_options,
                                       const std::filesystem::path& image_dir,
                                       const std::vector<PairMatches>& matches,
                                       const std::filesystem::path& work_dir,
                                       InitialSfmResult* result);

}  // namespace densesfm
