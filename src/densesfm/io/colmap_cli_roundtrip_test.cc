// Interoperability with the real COLMAP 3.8 program: our files must be
// readable by it, and its binary output must round-trip byte for byte.

#include <cstdlib>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "densesfm/io/colmap_model.h"
#include "densesfm/io/io_test_util.h"
#include "densesfm/mapping/colmap_process.h"
#include "densesfm/testing/testing.h"

namespace densesfm {
namespace {

using io_testing::ReadBytes;

// Runs colmap with its output in `log`; returns the exit status.
int RunColmap(const std::string& args, const std::filesystem::path& log) {
  const std::string command =
      fmt::format("'{}' {} > '{}' 2>&1", FindColmap().path.string(), args, log.string());
  return std::system(command.c_str());
}

std::string Quote(const std::filesystem::path& path) { return fmt::format("'{}'", path.string()); }

std::string Converter(const std::filesystem::path& in, const std::filesystem::path& out,
                      const char* type) {
  return fmt::format("model_converter --input_path {} --output_path {} --output_type {}", Quote(in),
                     Quote(out), type);
}

#define REQUIRE_COLMAP() \
  if (!testing::HaveColmap()) GTEST_SKIP() << "COLMAP not found; skipping COLMAP interop test"

// COLMAP normalises quaternions on reading, which may move the last bit.
constexpr double kQuatTolerance = 1e-15;

TEST(ColmapInterop, ColmapBinaryRoundTripsByteIdentically) {
  REQUIRE_COLMAP();
  const auto dir = testing::MakeScratchDir();
  const Reconstruction model = io_testing::MakeTestModel();
  WriteColmapModelText(model, dir / "T");
  std::filesystem::create_directories(dir / "B");
  ASSERT_EQ(RunColmap(Converter(dir / "T", dir / "B", "BIN"), dir / "log.txt"), 0)
      << ReadBytes(dir / "log.txt");
  const Reconstruction from_colmap = ReadColmapModelBinary(dir / "B");
  io_testing::ExpectModelsEqual(model, from_colmap, kQuatTolerance);
  WriteColmapModelBinary(from_colmap, dir / "C");
  for (const char* name : {"cameras.bin", "images.bin", "points3D.bin"}) {
    const std::string b = ReadBytes(dir / "B" / name);
    EXPECT_FALSE(b.empty()) << name;
    EXPECT_EQ(b, ReadBytes(dir / "C" / name)) << name << " differs after our read/write";
  }
}

TEST(ColmapInterop, SharedGroundTruthConvertedByColmapRoundTrips) {
  REQUIRE_COLMAP();
  DENSESFM_REQUIRE_SHARED_DATASET(dataset, "strecha-fountain-P11");
  const auto dir = testing::MakeScratchDir();
  std::filesystem::create_directories(dir / "B");
  ASSERT_EQ(RunColmap(Converter(dataset / "gt-colmap", dir / "B", "BIN"), dir / "log.txt"), 0)
      << ReadBytes(dir / "log.txt");
  const Reconstruction from_colmap = ReadColmapModelBinary(dir / "B");
  EXPECT_EQ(from_colmap.Images().size(), 11u);
  io_testing::ExpectModelsEqual(ReadColmapModelText(dataset / "gt-colmap"), from_colmap,
                                kQuatTolerance);
  WriteColmapModelBinary(from_colmap, dir / "C");
  for (const char* name : {"cameras.bin", "images.bin", "points3D.bin"}) {
    EXPECT_EQ(ReadBytes(dir / "B" / name), ReadBytes(dir / "C" / name)) << name;
  }
}

TEST(ColmapInterop, ColmapReadsOurBinaryAndWritesTheSameModelAsText) {
  REQUIRE_COLMAP();
  const auto dir = testing::MakeScratchDir();
  const Reconstruction model = io_testing::MakeTestModel();
  WriteColmapModelBinary(model, dir / "ours");
  std::filesystem::create_directories(dir / "txt");
  ASSERT_EQ(RunColmap(Converter(dir / "ours", dir / "txt", "TXT"), dir / "log.txt"), 0)
      << ReadBytes(dir / "log.txt");
  io_testing::ExpectModelsEqual(model, ReadColmapModelText(dir / "txt"), kQuatTolerance);
}

TEST(ColmapInterop, ColmapModelAnalyzerAcceptsOurModels) {
  REQUIRE_COLMAP();
  const auto dir = testing::MakeScratchDir();
  const Reconstruction model = io_testing::MakeTestModel();
  WriteColmapModelBinary(model, dir / "bin");
  WriteColmapModelText(model, dir / "txt");
  for (const char* sub : {"bin", "txt"}) {
    const auto log = dir / (std::string(sub) + ".log");
    EXPECT_EQ(RunColmap(fmt::format("model_analyzer --path {}", Quote(dir / sub)), log), 0)
        << ReadBytes(log);
    // The analyser reports what it read; the counts must match ours.
    EXPECT_NE(ReadBytes(log).find("Registered images: 4"), std::string::npos) << ReadBytes(log);
    EXPECT_NE(ReadBytes(log).find("Points: 4"), std::string::npos) << ReadBytes(log);
  }
}

}  // namespace
}  // namespace densesfm
