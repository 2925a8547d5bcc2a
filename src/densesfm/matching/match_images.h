#pragma once
// Pair selection and the matching driver: runs pairs in parallel, stores each
// pair as it finishes, never recomputes a stored pair, and records failures.

#include <filesystem>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "densesfm/matching/dense_matcher.h"
#include "densesfm/matching/epipm.h"
#include "densesfm/matching/match_store.h"
#include "densesfm/matching/matching_options.h"

namespace densesfm {

using ImagePair = std::pair<std::string, std::string>;

// Image files (jpg, jpeg, png, tif, tiff, bmp, pgm, ppm) under dir, as sorted
// paths relative to it.
std::vector<std::string> ListImages(const std::filesystem::path& dir);

// COLMAP pair list: "NAME_A NAME_B" per line, '#' comments, blank lines;
// throws Error with file:line for malformed lines or unknown names (when
// known_names is not empty). Duplicates and self-pairs are dropped.
std::vector<ImagePair> ReadPairsFile(const std::filesystem::path& path,
                                     const std::vector<std::string>& known_names = {});

// Writes pairs in that format (atomically), after a '#' header line.
void WritePairsFile(const std::filesystem::path& path, const std::vector<ImagePair>& pairs,
                    const std::string& header);

std::vector<ImagePair> ExhaustivePairs(const std::vector<std::string>& names);

// Each image with the next `neighbours` in the given order.
std::vector<ImagePair> SequentialPairs(const std::vector<std::string>& names, int neighbours);

struct PairSelectionSummary {
  std::string method;  // "exhaustive", "retrieval" or "sequential".
  size_t num_pairs = 0;
  size_t num_verified_candidates = 0;  // Retrieval: pairs SIFT-verified to rank partners.
  double seconds = 0.0;
};

// The pairs options.pair_selection asks for (MatchingOptions). Retrieval
// verifies only the VLAD shortlists, so its cost grows with images times
// retrieval_shortlist rather than with all pairs.
std::vector<ImagePair> SelectPairs(const std::filesystem::path& image_dir,
                                   const std::vector<std::string>& names,
                                   const MatchingOptions& options,
                                   PairSelectionSummary* summary = nullptr);

class FeatureCache;

// The matcher options.matcher names, using num_threads threads inside a pair;
// cache (EpiPM's SIFT features) may be shared between matchers. EpiPM seeds
// the pairs `known` holds with their geometry; learned matchers ignore it.
std::unique_ptr<DenseMatcher> CreateDenseMatcher(
    const MatchingOptions& options, std::shared_ptr<FeatureCache> cache, int num_threads,
    std::shared_ptr<const KnownPairGeometries> known = nullptr);

struct MatchSummary {
  int num_pairs = 0;
  int num_computed = 0;
  int num_skipped = 0;  // Already in the store.
  int num_failed = 0;
  size_t num_matches = 0;  // Over the computed pairs.
};

// known: geometry that seeds EpiPM for the pairs it holds (pose-guided
// matching), instead of SIFT's.
MatchSummary MatchImages(const std::filesystem::path& image_dir,
                         const std::vector<std::string>& names, const std::vector<ImagePair>& pairs,
                         const MatchingOptions& options, const MatchStore& store,
                         std::shared_ptr<const KnownPairGeometries> known = nullptr);

}  // namespace densesfm
