#pragma once
// Writes the tables of a COLMAP 3.8 SQLite database that incremental mapping
// reads: cameras, images, keypoints, matches and two_view_geometries. Blob
// layouts and the pair_id formula are COLMAP 3.8's (its database.cc;
// docs/DESIGN.md, "External formats").

#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/camera.h"
#include "densesfm/scene/types.h"

struct sqlite3;

namespace densesfm {

// 2147483647 * min(id1, id2) + max(id1, id2), as COLMAP 3.8 computes it.
uint64_t ColmapPairId(image_t image_id1, image_t image_id2);

// Rows in a table of an existing database (e.g. verified pairs).
size_t CountDatabaseRows(const std::filesystem::path& path, const std::string& table);
// Image pairs (smaller id first) with verified inliers.
std::vector<std::pair<image_t, image_t>> VerifiedPairs(const std::filesystem::path& path);

class ColmapDatabase {
 public:
  // Creates the file with COLMAP 3.8's schema (fails if it already exists, so
  // stale rows never mix with new ones).
  static ColmapDatabase Create(const std::filesystem::path& path);
  // Opens a database this class created (e.g. to change cameras between
  // mapper runs); throws Error naming the file when it cannot be opened.
  static ColmapDatabase Open(const std::filesystem::path& path);
  ~ColmapDatabase();
  ColmapDatabase(ColmapDatabase&& other) noexcept;
  ColmapDatabase& operator=(ColmapDatabase&&) = delete;
  ColmapDatabase(const ColmapDatabase&) = delete;
  ColmapDatabase& operator=(const ColmapDatabase&) = delete;

  // prior_focal_length: whether COLMAP may trust the focal length.
  void WriteCamera(const Camera& camera, bool prior_focal_length);
  // Replaces the parameters of an existing camera row.
  void UpdateCamera(const Camera& camera, bool prior_focal_length);
  void WriteImage(image_t image_id, const std::string& name, camera_t camera_id);
  // Keypoints in COLMAP pixels (top-left corner at 0,0), stored as N x 2 float32.
  void WriteKeypoints(image_t image_id, const std::vector<Eigen::Vector2f>& keypoints);
  // Index pairs (keypoint in image_id1, keypoint in image_id2); swapped
  // internally when image_id1 > image_id2 as COLMAP expects.
  void WriteMatches(image_t image_id1, image_t image_id2,
                    const std::vector<std::pair<uint32_t, uint32_t>>& matches);
  // Verified inliers with a configuration (2 = calibrated, 3 = uncalibrated).
  void WriteTwoViewGeometry(image_t image_id1, image_t image_id2,
                            const std::vector<std::pair<uint32_t, uint32_t>>& inliers, int config);

  void BeginTransaction();
  void CommitTransaction();

  size_t CountRows(const std::string& table) const;

 private:
  ColmapDatabase(sqlite3* db, std::filesystem::path path) : db_(db), path_(std::move(path)) {}
  void Execute(const std::string& sql) const;
  void WriteMatchBlob(const std::string& table, image_t image_id1, image_t image_id2,
                      const std::vector<std::pair<uint32_t, uint32_t>>& matches, int config);

  sqlite3* db_ = nullptr;
  std::filesystem::path path_;
};

}  // namespace densesfm
