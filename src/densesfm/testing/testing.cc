#include "densesfm/testing/testing.h"

#include <cstdlib>

#include <gtest/gtest.h>

#include "densesfm/mapping/colmap_process.h"
#include "densesfm/util/error.h"

namespace densesfm::testing {

std::filesystem::path SourceDir() {
  if (const char* env = std::getenv("DENSESFM_SOURCE_DIR"); env != nullptr && *env != '\0') {
    return env;
  }
  return DENSESFM_DEFAULT_SOURCE_DIR;
}

std::filesystem::path TestDataDir() { return SourceDir() / "tests" / "data"; }

std::optional<std::filesystem::path> SharedDataDir() {
  std::filesystem::path dir;
  if (const char* env = std::getenv("DENSESFM_SHARED_DATA"); env != nullptr && *env != '\0') {
    dir = env;
  } else {
    dir = SourceDir().parent_path() / "shared" / "data";
  }
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) return std::nullopt;
  return dir;
}

std::optional<std::filesystem::path> SharedDataset(const std::string& name) {
  const auto root = SharedDataDir();
  if (!root) return std::nullopt;
  std::error_code ec;
  if (!std::filesystem::is_directory(*root / name, ec)) return std::nullopt;
  return *root / name;
}

std::filesystem::path MakeScratchDir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = "densesfm-test";
  if (info != nullptr) name += std::string("-") + info->test_suite_name() + "-" + info->name();
  for (char& c : name) {
    if (c == '/') c = '_';
  }
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

bool HaveColmap() {
  static const bool found = [] {
    try {
      FindColmap();
      return true;
    } catch (const Error&) {
      return false;
    }
  }();
  return found;
}

}  // namespace densesfm::testing
