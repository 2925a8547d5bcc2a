#include "densesfm/mapping/colmap_database.h"

#include <sqlite3.h>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

// COLMAP 3.8's schema (src/base/database.cc), so a database we create is one
// COLMAP would have created itself.
constexpr const char* kSchema = R"sql(
CREATE TABLE IF NOT EXISTS cameras (camera_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  model INTEGER NOT NULL, width INTEGER NOT NULL, height INTEGER NOT NULL, params BLOB,
  prior_focal_length INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS images (image_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  name TEXT NOT NULL UNIQUE, camera_id INTEGER NOT NULL, prior_qw REAL, prior_qx REAL,
  prior_qy REAL, prior_qz REAL, prior_tx REAL, prior_ty REAL, prior_tz REAL,
  CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647),
  FOREIGN KEY(camera_id) REFERENCES cameras(camera_id));
CREATE UNIQUE INDEX IF NOT EXISTS index_name ON images(name);
CREATE TABLE IF NOT EXISTS keypoints (image_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB,
  FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS descriptors (image_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB,
  FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE IF NOT EXISTS matches (pair_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB);
CREATE TABLE IF NOT EXISTS two_view_geometries (pair_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL, cols INTEGER NOT NULL, data BLOB, config INTEGER NOT NULL,
  F BLOB, E BLOB, H BLOB, qvec BLOB, tvec BLOB);
)sql";

// Binds model, width, height, params and prior_focal_length to the
// parameters first..first+4.
void BindCameraColumns(sqlite3_stmt* stmt, int first, const Camera& camera,
                       bool prior_focal_length) {
  sqlite3_bind_int64(stmt, first, static_cast<int>(camera.model_id));
  sqlite3_bind_int64(stmt, first + 1, static_cast<sqlite3_int64>(camera.width));
  sqlite3_bind_int64(stmt, first + 2, static_cast<sqlite3_int64>(camera.height));
  sqlite3_bind_blob(stmt, first + 3, camera.params.data(),
                    static_cast<int>(camera.params.size() * sizeof(double)), SQLITE_TRANSIENT);
  sqlite3_bind_int64(stmt, first + 4, prior_focal_length ? 1 : 0);
}

class Statement {
 public:
  Statement(sqlite3* db, const char* sql, const std::filesystem::path& path) : path_(path) {
    if (sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK) {
      ThrowError("{}: cannot prepare statement: {}", path_.string(), sqlite3_errmsg(db));
    }
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  sqlite3_stmt* get() { return stmt_; }
  void Step(sqlite3* db) {
    if (sqlite3_step(stmt_) != SQLITE_DONE) {
      ThrowError("{}: write failed: {}", path_.string(), sqlite3_errmsg(db));
    }
  }

 private:
  sqlite3_stmt* stmt_ = nullptr;
  std::filesystem::path path_;
};

}  // namespace

constexpr uint64_t kColmapMaxImageId = 2147483647;  // COLMAP's pair_id multiplier.

uint64_t ColmapPairId(image_t image_id1, image_t image_id2) {
  const uint64_t a = std::min(image_id1, image_id2), b = std::max(image_id1, image_id2);
  return kColmapMaxImageId * a + b;
}

namespace {

// `action` names the attempt in the error ("open", "create").
sqlite3* OpenSqlite(const std::filesystem::path& path, int flags, const char* action) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, flags, nullptr) != SQLITE_OK) {
    const std::string message = db != nullptr ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    ThrowError("{}: cannot {} database: {}", path.string(), action, message);
  }
  return db;
}

sqlite3* OpenReadOnly(const std::filesystem::path& path) {
  return OpenSqlite(path, SQLITE_OPEN_READONLY, "open");
}

}  // namespace

size_t CountDatabaseRows(const std::filesystem::path& path, const std::string& table) {
  sqlite3* db = OpenReadOnly(path);
  size_t count = 0;
  {
    const std::string sql = "SELECT COUNT(*) FROM " + table + ";";
    Statement stmt(db, sql.c_str(), path);
    if (sqlite3_step(stmt.get()) == SQLITE_ROW) {
      count = static_cast<size_t>(sqlite3_column_int64(stmt.get(), 0));
    }
  }
  sqlite3_close(db);
  return count;
}

std::vector<std::pair<image_t, image_t>> VerifiedPairs(const std::filesystem::path& path) {
  sqlite3* db = OpenReadOnly(path);
  std::vector<std::pair<image_t, image_t>> pairs;
  {
    Statement stmt(db, "SELECT pair_id FROM two_view_geometries WHERE rows > 0 ORDER BY pair_id;",
                   path);
    while (sqlite3_step(stmt.get()) == SQLITE_ROW) {
      const auto pair_id = static_cast<uint64_t>(sqlite3_column_int64(stmt.get(), 0));
      pairs.emplace_back(static_cast<image_t>(pair_id / kColmapMaxImageId),
                         static_cast<image_t>(pair_id % kColmapMaxImageId));
    }
  }
  sqlite3_close(db);
  return pairs;
}

ColmapDatabase ColmapDatabase::Create(const std::filesystem::path& path) {
  if (std::filesystem::exists(path)) {
    ThrowError("{}: database already exists; remove it first", path.string());
  }
  ColmapDatabase database(OpenSqlite(path, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, "create"),
                          path);
  database.Execute(kSchema);
  return database;
}

ColmapDatabase ColmapDatabase::Open(const std::filesystem::path& path) {
  return ColmapDatabase(OpenSqlite(path, SQLITE_OPEN_READWRITE, "open"), path);
}

ColmapDatabase::~ColmapDatabase() {
  if (db_ != nullptr) sqlite3_close(db_);
}

ColmapDatabase::ColmapDatabase(ColmapDatabase&& other) noexcept
    : db_(other.db_), path_(std::move(other.path_)) {
  other.db_ = nullptr;
}

void ColmapDatabase::Execute(const std::string& sql) const {
  char* error = nullptr;
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &error) != SQLITE_OK) {
    const std::string message = error != nullptr ? error : "unknown error";
    sqlite3_free(error);
    ThrowError("{}: {}", path_.string(), message);
  }
}

void ColmapDatabase::BeginTransaction() { Execute("BEGIN TRANSACTION;"); }
void ColmapDatabase::CommitTransaction() { Execute("COMMIT;"); }

void ColmapDatabase::WriteCamera(const Camera& camera, bool prior_focal_length) {
  Statement stmt(db_,
                 "INSERT INTO cameras(camera_id, model, width, height, params, "
                 "prior_focal_length) VALUES(?, ?, ?, ?, ?, ?);",
                 path_);
  sqlite3_bind_int64(stmt.get(), 1, camera.camera_id);
  BindCameraColumns(stmt.get(), 2, camera, prior_focal_length);
  stmt.Step(db_);
}

void ColmapDatabase::UpdateCamera(const Camera& camera, bool prior_focal_length) {
  Statement stmt(db_,
                 "UPDATE cameras SET model = ?, width = ?, height = ?, params = ?, "
                 "prior_focal_length = ? WHERE camera_id = ?;",
                 path_);
  BindCameraColumns(stmt.get(), 1, camera, prior_focal_length);
  sqlite3_bind_int64(stmt.get(), 6, camera.camera_id);
  stmt.Step(db_);
  if (sqlite3_changes(db_) != 1) {
    ThrowError("{}: no camera {} to update", path_.string(), camera.camera_id);
  }
}

void ColmapDatabase::WriteImage(image_t image_id, const std::string& name, camera_t camera_id) {
  Statement stmt(db_, "INSERT INTO images(image_id, name, camera_id) VALUES(?, ?, ?);", path_);
  sqlite3_bind_int64(stmt.get(), 1, image_id);
  sqlite3_bind_text(stmt.get(), 2, name.c_str(), static_cast<int>(name.size()), SQLITE_TRANSIENT);
  sqlite3_bind_int64(stmt.get(), 3, camera_id);
  stmt.Step(db_);
}

void ColmapDatabase::WriteKeypoints(image_t image_id,
                                    const std::vector<Eigen::Vector2f>& keypoints) {
  std::vector<float> data;
  data.reserve(keypoints.size() * 2);
  for (const Eigen::Vector2f& k : keypoints) {
    data.push_back(k.x());
    data.push_back(k.y());
  }
  Statement stmt(db_, "INSERT INTO keypoints(image_id, rows, cols, data) VALUES(?, ?, 2, ?);",
                 path_);
  sqlite3_bind_int64(stmt.get(), 1, image_id);
  sqlite3_bind_int64(stmt.get(), 2, static_cast<sqlite3_int64>(keypoints.size()));
  sqlite3_bind_blob(stmt.get(), 3, data.data(), static_cast<int>(data.size() * sizeof(float)),
                    SQLITE_TRANSIENT);
  stmt.Step(db_);
}

void ColmapDatabase::WriteMatchBlob(const std::string& table, image_t image_id1, image_t image_id2,
                                    const std::vector<std::pair<uint32_t, uint32_t>>& matches,
                                    int config) {
  const bool swap = image_id1 > image_id2;
  std::vector<uint32_t> data;
  data.reserve(matches.size() * 2);
  for (const auto& [i1, i2] : matches) {
    data.push_back(swap ? i2 : i1);
    data.push_back(swap ? i1 : i2);
  }
  const std::string sql =
      table == "matches" ? "INSERT INTO matches(pair_id, rows, cols, data) VALUES(?, ?, 2, ?);"
                         : "INSERT INTO two_view_geometries(pair_id, rows, cols, data, config) "
                           "VALUES(?, ?, 2, ?, ?);";
  Statement stmt(db_, sql.c_str(), path_);
  sqlite3_bind_int64(stmt.get(), 1, static_cast<sqlite3_int64>(ColmapPairId(image_id1, image_id2)));
  sqlite3_bind_int64(stmt.get(), 2, static_cast<sqlite3_int64>(matches.size()));
  sqlite3_bind_blob(stmt.get(), 3, data.data(), static_cast<int>(data.size() * sizeof(uint32_t)),
                    SQLITE_TRANSIENT);
  if (table != "matches") sqlite3_bind_int64(stmt.get(), 4, config);
  stmt.Step(db_);
}

void ColmapDatabase::WriteMatches(image_t image_id1, image_t image_id2,
                                  const std::vector<std::pair<uint32_t, uint32_t>>& matches) {
  WriteMatchBlob("matches", image_id1, image_id2, matches, 0);
}

void ColmapDatabase::WriteTwoViewGeometry(image_t image_id1, image_t image_id2,
                                          const std::vector<std::pair<uint32_t, uint32_t>>& inliers,
                                          int config) {
  WriteMatchBlob("two_view_geometries", image_id1, image_id2, inliers, config);
}

size_t ColmapDatabase::CountRows(const std::string& table) const {
  const std::string sql = "SELECT COUNT(*) FROM " + table + ";";
  Statement stmt(db_, sql.c_str(), path_);
  if (sqlite3_step(stmt.get()) != SQLITE_ROW)
    ThrowError("{}: cannot count {}", path_.string(), table);
  return static_cast<size_t>(sqlite3_column_int64(stmt.get(), 0));
}

}  // namespace densesfm
