#include "densesfm/testing/testing.h"

#include <cstdlib>

#include <gtest/gtest.h>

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

Rigid3d LookAt(const Eigen::Vector3d& centre, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - centre).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d r;
  r.row(0) = x;
  r.row(1) = y;
  r.row(2) = z;
  const Eigen::Quaterniond q(r);
  return Rigid3d(q, -(q * centre));
}

}  // namespace densesfm::testing
