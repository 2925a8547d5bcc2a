#pragma once
// On-disk store of verified matches: one versioned binary file per pair in an
// output directory, written atomically so an interrupted run can resume.
//
// File layout (little-endian): magic "DSFMMTCH", u32 version (1), u32 status
// (0 ok, 1 failed), u32+bytes name_a, u32+bytes name_b, u32+bytes failure
// reason, u64 count, count x 5 float32 (xa ya xb yb certainty, original pixels,
// COLMAP convention), u64 FNV-1a checksum of everything before it.

#include <chrono>
#include <filesystem>
#include <string>
#include <vector>

#include "densesfm/matching/sampling.h"

namespace densesfm {

struct PairMatches {
  std::string name_a, name_b;
  std::string failure;  // Empty on success.
  std::vector<PointMatch> matches;

  bool ok() const { return failure.empty(); }
};

void WritePairMatchesFile(const std::filesystem::path& path, const PairMatches& pair);
// Throws Error naming the file for missing, truncated or corrupt files.
PairMatches ReadPairMatchesFile(const std::filesystem::path& path);

class MatchStore {
 public:
  explicit MatchStore(std::filesystem::path dir);  // Creates dir.

  const std::filesystem::path& dir() const { return dir_; }
  std::filesystem::path PairPath(const std::string& name_a, const std::string& name_b) const;
  bool Contains(const std::string& name_a, const std::string& name_b) const;
  void Write(const PairMatches& pair) const;
  PairMatches Read(const std::string& name_a, const std::string& name_b) const;
  // Every pair file in the directory, sorted by (name_a, name_b).
  std::vector<PairMatches> ReadAll() const;
  // Removes temporary files that killed writers left (older than min_age; a
  // live writer holds its temporary for the moment of one write); returns
  // how many. Several processes may write into one store at once, each pair
  // being one atomic rename.
  size_t RemoveAbandonedTemporaries(std::chrono::seconds min_age) const;

 private:
  std::filesystem::path dir_;
};

// Text export: per pair "NAME_A NAME_B N", then N lines "xa ya xb yb certainty".
void ExportMatchesText(const MatchStore& store, const std::filesystem::path& output);

}  // namespace densesfm
