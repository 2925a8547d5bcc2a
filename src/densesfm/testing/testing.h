#pragma once
// Utilities shared by the unit tests: repository paths, the optional shared
// data sets, and scratch directories.

#include <filesystem>
#include <optional>
#include <string>

namespace densesfm::testing {

// Repository root (from the DENSESFM_SOURCE_DIR environment set by CTest, or
// the compile-time path as a fallback).
std::filesystem::path SourceDir();
// Folder with committed test inputs: <root>/tests/data.
std::filesystem::path TestDataDir();
// ../shared/data beside the repository, or $DENSESFM_SHARED_DATA; empty when
// it does not exist.
std::optional<std::filesystem::path> SharedDataDir();
// A shared data set folder such as "strecha-fountain-P11", if present.
std::optional<std::filesystem::path> SharedDataset(const std::string& name);
// A fresh, empty directory unique to the running test.
std::filesystem::path MakeScratchDir();
// True when COLMAP runs (FindColmap: $DENSESFM_COLMAP or PATH).
bool HaveColmap();

}  // namespace densesfm::testing

// Skips the test with a message when a shared data set is absent; otherwise
// declares `var` as its path.
#define DENSESFM_REQUIRE_SHARED_DATASET(var, name)                                      \
  const auto var##_optional = ::densesfm::testing::SharedDataset(name);                 \
  if (!var##_optional) {                                                                \
    GTEST_SKIP() << "shared data set '" << name                                         \
                 << "' not found (looked in ../shared/data and $DENSESFM_SHARED_DATA)"; \
  }                                                                                     \
  const std::filesystem::path var = *var##_optional
