#include "densesfm/matching/match_store.h"

#include <fstream>
#include <thread>
#include <vector>

#include <fmt/format.h>

#include <gtest/gtest.h>

#include "densesfm/testing/testing.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

PairMatches Sample() {
  PairMatches p;
  p.name_a = "dir/a 1.jpg";
  p.name_b = "b.png";
  p.matches = {{1.5f, 2.5f, 3.25f, 4.f, 0.9f}, {10.f, 20.f, 30.f, 40.f, 0.55f}};
  return p;
}

TEST(MatchStore, RoundTripAndContains) {
  MatchStore store(testing::MakeScratchDir() / "m");
  EXPECT_FALSE(store.Contains("dir/a 1.jpg", "b.png"));
  store.Write(Sample());
  PairMatches failed;
  failed.name_a = "c.png";
  failed.name_b = "d.png";
  failed.failure = "pair failed: only 3 SIFT matches";
  store.Write(failed);
  EXPECT_TRUE(store.Contains("dir/a 1.jpg", "b.png"));
  EXPECT_FALSE(store.Contains("b.png", "dir/a 1.jpg"));
  const PairMatches back = store.Read("dir/a 1.jpg", "b.png");
  ASSERT_EQ(back.matches.size(), 2u);
  EXPECT_EQ(back.matches[0].xb, 3.25f);
  EXPECT_EQ(back.matches[1].certainty, 0.55f);
  EXPECT_TRUE(back.ok());
  const PairMatches f = store.Read("c.png", "d.png");
  EXPECT_EQ(f.failure, failed.failure);
  EXPECT_TRUE(f.matches.empty());
  EXPECT_EQ(store.ReadAll().size(), 2u);

  const auto text = store.dir().parent_path() / "matches.txt";
  ExportMatchesText(store, text);
  EXPECT_EQ(ReadFileToString(text),
            "c.png d.png 0\n"
            "dir/a 1.jpg b.png 2\n1.5 2.5 3.25 4 0.9\n10 20 30 40 0.55\n");
}

// Processes that fill one store at once (the tasks of a sharded run) write
// disjoint pairs, each file by one rename; readers see whole files only.
TEST(MatchStore, ConcurrentWritersAndKilledWriters) {
  MatchStore store(testing::MakeScratchDir() / "m");
  std::vector<std::thread> writers;
  for (int w = 0; w < 4; ++w) {
    writers.emplace_back([&store, w] {
      const MatchStore own(store.dir());
      for (int i = 0; i < 25; ++i) {
        PairMatches p = Sample();
        p.name_a = fmt::format("w{}_{}.png", w, i);
        own.Write(p);
      }
    });
  }
  for (auto& writer : writers) writer.join();
  EXPECT_EQ(store.ReadAll().size(), 100u);

  // What a writer killed in the middle of a write leaves behind.
  const auto stale = store.PairPath("x.png", "y.png").string() + kTemporarySuffix + "node7.123.0";
  WriteFileAtomically(stale, "partial");
  EXPECT_FALSE(store.Contains("x.png", "y.png"));
  EXPECT_EQ(store.ReadAll().size(), 100u);
  EXPECT_EQ(store.RemoveAbandonedTemporaries(std::chrono::hours(1)), 0u);  // Could be live.
  std::filesystem::last_write_time(
      stale, std::filesystem::file_time_type::clock::now() - std::chrono::hours(2));
  EXPECT_EQ(store.RemoveAbandonedTemporaries(std::chrono::hours(1)), 1u);
  EXPECT_FALSE(std::filesystem::exists(stale));
  EXPECT_EQ(store.ReadAll().size(), 100u);
}

void ExpectError(const std::filesystem::path& path, const std::string& part) {
  try {
    ReadPairMatchesFile(path);
    FAIL() << "no error for " << part;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(path.filename().string()), std::string::npos);
  }
}

TEST(MatchStore, CorruptFilesGiveClearErrors) {
  const auto dir = testing::MakeScratchDir();
  const auto path = dir / "p.dsfm-matches";
  WritePairMatchesFile(path, Sample());
  const std::string good = ReadFileToString(path);
  const auto write = [&](const std::string& s) { WriteFileAtomically(path, s); };

  write(good.substr(0, good.size() - 13));
  ExpectError(path, "truncated");
  write(good.substr(0, 20));
  ExpectError(path, "truncated");
  std::string bad = good;
  bad[0] = 'X';
  write(bad);
  ExpectError(path, "bad magic");
  bad = good;
  bad[8] = 9;  // Version.
  write(bad);
  ExpectError(path, "version 9");
  bad = good;
  bad[bad.size() - 20] ^= 0x40;  // A coordinate byte.
  write(bad);
  ExpectError(path, "checksum");
  write(good + "x");
  ExpectError(path, "trailing");
  ExpectError(dir / "missing.dsfm-matches", "missing.dsfm-matches");
}

}  // namespace
}  // namespace densesfm
