// The importers against the shared data sets' gt-colmap/ conversions, plus
// geometric sanity checks that do not depend on that conversion.

#include "densesfm/gt/gt_import.h"

#include <cmath>
#include <fstream>
#include <regex>

#include <gtest/gtest.h>

#include "densesfm/gt/test_util.h"
#include "densesfm/testing/testing.h"

namespace densesfm {
namespace {

// Imports `dir` and requires it to match dir/gt-colmap within the tolerances
// of the brief: intrinsics 1e-6 relative, centres 1e-6 of the scene extent,
// rotations 1e-6 rad.
Reconstruction ExpectMatchesGtColmap(const std::filesystem::path& dir, GtFormat format,
                                     const GtImportOptions& options = GtImportOptions()) {
  const Reconstruction rec = ImportGroundTruth(format, dir, options);
  const gt_test::TextModel expected = gt_test::ReadTextModel(dir / "gt-colmap");
  EXPECT_EQ(rec.Images().size(), expected.images.size());
  EXPECT_EQ(rec.Cameras().size(), expected.cameras.size());

  std::vector<Eigen::Vector3d> centers;
  for (const auto& [name, image] : expected.images) {
    centers.push_back(-(image.q.inverse() * image.t));
  }
  Eigen::Vector3d lo = centers[0], hi = centers[0];
  for (const auto& c : centers) {
    lo = lo.cwiseMin(c);
    hi = hi.cwiseMax(c);
  }
  const double scene_scale = (hi - lo).norm();

  for (const auto& [name, want] : expected.images) {
    const Image* image = rec.FindImageWithName(name);
    if (image == nullptr) {
      ADD_FAILURE() << "missing image " << name;
      continue;
    }
    const Camera& camera = rec.CameraOf(*image);
    const gt_test::TextCamera& want_camera = expected.cameras.at(want.camera_id);
    EXPECT_EQ(camera.ModelName(), want_camera.model);
    EXPECT_EQ(camera.width, want_camera.width);
    EXPECT_EQ(camera.height, want_camera.height);
    EXPECT_EQ(camera.params.size(), want_camera.params.size());
    if (camera.params.size() != want_camera.params.size()) continue;
    for (size_t i = 0; i < camera.params.size(); ++i) {
      EXPECT_NEAR(camera.params[i], want_camera.params[i], 1e-6 * std::abs(want_camera.params[i]))
          << name << " param " << i;
    }
    const double angle = image->cam_from_world.rotation.angularDistance(want.q);
    EXPECT_LT(angle, 1e-6) << name;
    const Eigen::Vector3d want_center = -(want.q.inverse() * want.t);
    EXPECT_LT((image->ProjectionCenter() - want_center).norm(), 1e-6 * scene_scale) << name;
  }
  return rec;
}

// Projects a world point; false when it is behind the camera or outside.
bool ProjectsInside(const Reconstruction& rec, const Image& image, const Eigen::Vector3d& x) {
  const Camera& camera = rec.CameraOf(image);
  Eigen::Vector2d xy;
  if (!camera.ProjectPoint(image.cam_from_world * x, &xy)) return false;
  return xy.x() >= 0 && xy.y() >= 0 && xy.x() <= static_cast<double>(camera.width) &&
         xy.y() <= static_cast<double>(camera.height);
}

// The box centre from the Middlebury README's two "(x y z)" corner lines.
Eigen::Vector3d MiddleburyBoxCenter(const std::filesystem::path& readme) {
  std::ifstream file(readme);
  const std::string text((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  const std::regex corner(R"(\(\s*(-?[0-9.eE+-]+)\s+(-?[0-9.eE+-]+)\s+(-?[0-9.eE+-]+)\s*\))");
  std::vector<Eigen::Vector3d> corners;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), corner);
       it != std::sregex_iterator(); ++it) {
    corners.emplace_back(std::stod((*it)[1]), std::stod((*it)[2]), std::stod((*it)[3]));
  }
  EXPECT_EQ(corners.size(), 2u) << readme;
  if (corners.size() < 2) return Eigen::Vector3d::Zero();
  return 0.5 * (corners[0] + corners[1]);
}

void ExpectMiddlebury(const std::filesystem::path& dir) {
  const Reconstruction rec = ExpectMatchesGtColmap(dir, GtFormat::kMiddlebury);
  EXPECT_EQ(rec.Images().size(), 16u);
  const Eigen::Vector3d center = MiddleburyBoxCenter(dir / "README.txt");
  for (const auto& [id, image] : rec.Images()) {
    EXPECT_TRUE(ProjectsInside(rec, image, center)) << image.name;
  }
}

// The least-squares meeting point of all optical axes must lie in front of
// every camera and inside its image: the cameras look at one scene.
void ExpectStrecha(const std::filesystem::path& dir, size_t num_images) {
  const Reconstruction rec = ExpectMatchesGtColmap(dir, GtFormat::kStrecha);
  EXPECT_EQ(rec.Images().size(), num_images);
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const auto& [id, image] : rec.Images()) {
    const Eigen::Vector3d d = image.ViewingDirection();
    const Eigen::Matrix3d project_out = Eigen::Matrix3d::Identity() - d * d.transpose();
    A += project_out;
    b += project_out * image.ProjectionCenter();
  }
  const Eigen::Vector3d target = A.ldlt().solve(b);
  for (const auto& [id, image] : rec.Images()) {
    EXPECT_GT(image.ViewingDirection().dot(target - image.ProjectionCenter()), 0.0) << image.name;
    EXPECT_TRUE(ProjectsInside(rec, image, target)) << image.name;
  }
  // Strecha images are named after the camera files: "0000.jpg", ...
  EXPECT_NE(rec.FindImageWithName("0000.jpg"), nullptr);
}

TEST(GtShared, StrechaFountain) {
  DENSESFM_REQUIRE_SHARED_DATASET(dir, "strecha-fountain-P11");
  ExpectStrecha(dir, 11);
}

TEST(GtShared, StrechaHerzJesus) {
  DENSESFM_REQUIRE_SHARED_DATASET(dir, "strecha-Herz-Jesus-P8");
  ExpectStrecha(dir, 8);
}

TEST(GtShared, MiddleburyTemple) {
  DENSESFM_REQUIRE_SHARED_DATASET(dir, "middlebury-templeSparseRing");
  ExpectMiddlebury(dir);
}

TEST(GtShared, MiddleburyDino) {
  DENSESFM_REQUIRE_SHARED_DATASET(dir, "middlebury-dinoSparseRing");
  ExpectMiddlebury(dir);
}

TEST(GtShared, PavilionProjMatrix) {
  DENSESFM_REQUIRE_SHARED_DATASET(dir, "pavilion-chair");
  const Reconstruction rec = ExpectMatchesGtColmap(dir, GtFormat::kProjMatrix);
  EXPECT_EQ(rec.Images().size(), 25u);
  // Decomposed intrinsics differ by < 2e-4 px between frames: one camera.
  EXPECT_EQ(rec.Cameras().size(), 1u);
  EXPECT_NE(rec.FindImageWithName("001.png"), nullptr);
}

// cameras_sphere.npz holds all 49 views of scan37, the folder every third:
// each image imports the camera its file number names. gt-colmap keeps the
// DTU frame (world_mat without scale_mat) and shares one camera, the mean of
// the views' decomposed intrinsics, which differ by up to 0.0024 px.
TEST(GtShared, DtuSubsetOfTheViews) {
  DENSESFM_REQUIRE_SHARED_DATASET(dir, "dtu-scan37-17");
  GtImportOptions options;
  options.dtu_use_scale_mat = false;
  options.camera_share_tolerance_px = 3e-3;
  const Reconstruction rec = ExpectMatchesGtColmap(dir, GtFormat::kDtu, options);
  EXPECT_EQ(rec.Images().size(), 17u);
  EXPECT_NE(rec.FindImageWithName("000048.png"), nullptr);
}

}  // namespace
}  // namespace densesfm
