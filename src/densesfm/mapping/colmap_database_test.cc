#include "densesfm/mapping/colmap_database.h"

#include <cstring>

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <sqlite3.h>

#include "densesfm/testing/testing.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

TEST(ColmapDatabase, PairIdFormula) {
  EXPECT_EQ(ColmapPairId(1, 2), 2147483649ull);
  EXPECT_EQ(ColmapPairId(2, 1), 2147483649ull);
}

TEST(ColmapDatabase, WritesColmapBlobs) {
  const auto dir = testing::MakeScratchDir();
  const auto path = dir / "database.db";
  {
    ColmapDatabase db = ColmapDatabase::Create(path);
    db.BeginTransaction();
    db.WriteCamera(Camera::Create(1, CameraModelId::kSimpleRadial, 500, 640, 480), false);
    db.WriteImage(1, "a.png", 1);
    db.WriteImage(2, "b.png", 1);
    db.WriteKeypoints(1, {{1.5f, 2.5f}, {3.0f, 4.0f}});
    db.WriteKeypoints(2, {{5.0f, 6.0f}});
    db.WriteMatches(2, 1, {{0, 1}});  // Stored as (index in image 1, index in image 2).
    db.CommitTransaction();
    EXPECT_EQ(db.CountRows("images"), 2u);
  }
  EXPECT_THROW(ColmapDatabase::Create(path), Error);
  EXPECT_EQ(CountDatabaseRows(path, "matches"), 1u);

  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &raw), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  ASSERT_EQ(
      sqlite3_prepare_v2(raw, "SELECT pair_id, rows, cols, data FROM matches;", -1, &stmt, nullptr),
      SQLITE_OK);
  ASSERT_EQ(sqlite3_step(stmt), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int64(stmt, 0), 2147483649ll);
  EXPECT_EQ(sqlite3_column_int(stmt, 1), 1);
  EXPECT_EQ(sqlite3_column_int(stmt, 2), 2);
  uint32_t data[2];
  ASSERT_EQ(sqlite3_column_bytes(stmt, 3), 8);
  std::memcpy(data, sqlite3_column_blob(stmt, 3), 8);
  EXPECT_EQ(data[0], 1u);
  EXPECT_EQ(data[1], 0u);
  sqlite3_finalize(stmt);
  ASSERT_EQ(sqlite3_prepare_v2(raw, "SELECT model, params FROM cameras;", -1, &stmt, nullptr),
            SQLITE_OK);
  ASSERT_EQ(sqlite3_step(stmt), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int(stmt, 0), 2);
  EXPECT_EQ(sqlite3_column_bytes(stmt, 1), 4 * 8);
  sqlite3_finalize(stmt);
  sqlite3_close(raw);
}

TEST(ColmapDatabase, ReopensToUpdateCamerasAndListsVerifiedImages) {
  const auto dir = testing::MakeScratchDir();
  const auto path = dir / "database.db";
  EXPECT_THROW(ColmapDatabase::Open(path), Error);  // Not created yet.
  {
    ColmapDatabase db = ColmapDatabase::Create(path);
    db.WriteCamera(Camera::Create(1, CameraModelId::kSimpleRadial, 500, 640, 480), false);
    for (image_t id = 1; id <= 4; ++id) db.WriteImage(id, fmt::format("{}.png", id), 1);
    db.WriteTwoViewGeometry(3, 1, {{0, 0}, {1, 1}}, 3);
    db.WriteTwoViewGeometry(2, 4, {}, 1);  // Failed pair: no inliers.
    // The largest id COLMAP allows decodes back from the pair id.
    db.WriteTwoViewGeometry(2147483646, 5, {{0, 0}}, 3);
  }
  const std::vector<std::pair<image_t, image_t>> verified = {{1, 3}, {5, 2147483646}};
  EXPECT_EQ(VerifiedPairs(path), verified);
  Camera fixed = Camera::Create(1, CameraModelId::kSimpleRadial, 1234, 640, 480);
  {
    ColmapDatabase db = ColmapDatabase::Open(path);
    db.UpdateCamera(fixed, true);
    fixed.camera_id = 7;
    EXPECT_THROW(db.UpdateCamera(fixed, true), Error);  // No such camera.
  }
  sqlite3* raw = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &raw), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(raw, "SELECT params, prior_focal_length FROM cameras;", -1, &stmt,
                               nullptr),
            SQLITE_OK);
  ASSERT_EQ(sqlite3_step(stmt), SQLITE_ROW);
  double params[4];
  ASSERT_EQ(sqlite3_column_bytes(stmt, 0), 4 * 8);
  std::memcpy(params, sqlite3_column_blob(stmt, 0), sizeof params);
  EXPECT_EQ(params[0], 1234.0);
  EXPECT_EQ(sqlite3_column_int(stmt, 1), 1);
  EXPECT_EQ(sqlite3_step(stmt), SQLITE_DONE);
  sqlite3_finalize(stmt);
  sqlite3_close(raw);
}

}  // namespace
}  // namespace densesfm
