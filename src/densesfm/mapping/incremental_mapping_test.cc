#include "densesfm/mapping/incremental_mapping.h"

#include <cmath>
#include <fstream>
#include <iterator>
#include <random>
#include <string>

#include <gtest/gtest.h>

#include "densesfm/mapping/colmap_process.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

// Cameras on a 70-degree arc looking at random points around the origin.
struct SyntheticProblem {
  Reconstruction gt;
  std::vector<ImagePairCoordinateMatches> pairs;
};

SyntheticProblem MakeProblem(int num_images, int num_points, double noise_px) {
  SyntheticProblem problem;
  const Camera camera = Camera::Create(1, CameraModelId::kPinhole, 500, 640, 480);
  problem.gt.AddCamera(camera);
  for (int i = 0; i < num_images; ++i) {
    const double angle = (-35.0 + 70.0 * i / (num_images - 1)) * M_PI / 180.0;
    const Eigen::Vector3d center(5 * std::sin(angle), -0.5, -5 * std::cos(angle));
    const Eigen::Vector3d z = (-center).normalized();
    const Eigen::Vector3d x = Eigen::Vector3d::UnitY().cross(z).normalized();
    const Eigen::Vector3d y = z.cross(x);
    Eigen::Matrix3d r;
    r << x.transpose(), y.transpose(), z.transpose();
    Image image;
    image.image_id = static_cast<image_t>(i + 1);
    image.name = "img" + std::to_string(i) + ".png";
    image.camera_id = 1;
    image.cam_from_world = Rigid3d(Eigen::Quaterniond(r), -r * center);
    problem.gt.AddImage(image);
  }
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> uniform(-1.5, 1.5);
  std::normal_distribution<double> noise(0.0, noise_px);
  std::vector<Eigen::Vector3d> points;
  for (int p = 0; p < num_points; ++p)
    points.emplace_back(uniform(rng), uniform(rng), uniform(rng));
  for (image_t a = 1; a <= static_cast<image_t>(num_images); ++a) {
    for (image_t b = a + 1; b <= static_cast<image_t>(num_images); ++b) {
      ImagePairCoordinateMatches pair{a, b, {}};
      for (const Eigen::Vector3d& x : points) {
        Eigen::Vector2d xa, xb;
        if (!camera.ProjectPoint(problem.gt.GetImage(a).cam_from_world * x, &xa)) continue;
        if (!camera.ProjectPoint(problem.gt.GetImage(b).cam_from_world * x, &xb)) continue;
        pair.matches.push_back({xa + Eigen::Vector2d(noise(rng), noise(rng)),
                                xb + Eigen::Vector2d(noise(rng), noise(rng))});
      }
      problem.pairs.push_back(std::move(pair));
    }
  }
  return problem;
}

double RelativeRotationErrorDeg(const Reconstruction& gt, const Reconstruction& est, image_t a,
                                image_t b) {
  const auto rel = [](const Reconstruction& r, image_t i, image_t j) {
    return r.GetImage(j).cam_from_world.rotation * r.GetImage(i).cam_from_world.rotation.inverse();
  };
  return rel(gt, a, b).angularDistance(rel(est, a, b)) * 180.0 / M_PI;
}

// Maps the problem's pairs from COLMAP's default focal guess (1.2 x width),
// logs and work files in dir.
IncrementalMappingResult MapFromDefaultGuess(const SyntheticProblem& problem,
                                             const std::vector<MappingImage>& images,
                                             const std::filesystem::path& dir) {
  const Camera guess = Camera::Create(1, CameraModelId::kSimpleRadial, 768, 640, 480);
  IncrementalMappingOptions options;
  options.num_threads = 2;
  return RunIncrementalMapping(options, {guess}, /*prior_focal_length=*/false, images,
                               problem.pairs, dir, dir / "work");
}

TEST(IncrementalMapping, RegistersSyntheticSceneWithUnknownFocalLength) {
  if (!testing::HaveColmap()) GTEST_SKIP() << "colmap not found on PATH";
  const SyntheticProblem problem = MakeProblem(6, 1500, 0.3);
  // Start from a wrong focal length (1.2 x width, COLMAP's default guess).
  std::vector<MappingImage> images;
  for (const auto& [id, image] : problem.gt.Images()) images.push_back({id, image.name, 1, 1.0});
  const auto dir = testing::MakeScratchDir();
  const IncrementalMappingResult result = MapFromDefaultGuess(problem, images, dir);
  EXPECT_TRUE(result.unregistered_images.empty());
  ASSERT_EQ(result.model.Images().size(), 6u);
  EXPECT_GT(result.num_verified_pairs, 10u);
  EXPECT_GT(result.model.Points3D().size(), 500u);
  EXPECT_NEAR(result.model.GetCamera(1).MeanFocalLength(), 500.0, 10.0);
  for (image_t a = 1; a <= 6; ++a) {
    for (image_t b = a + 1; b <= 6; ++b) {
      EXPECT_LT(RelativeRotationErrorDeg(problem.gt, result.model, a, b), 0.5);
    }
  }
  EXPECT_TRUE(std::filesystem::exists(dir / "work" / "colmap.log"));
  // glog's own log files land in the work folder, not in /tmp.
  EXPECT_TRUE(std::filesystem::exists(dir / "work" / "glog" / "colmap.INFO"));
}

// COLMAP's steps run on one thread even when more are given, so the same
// matches give the same model (with 2 they did not, on real scenes).
TEST(IncrementalMapping, SameMatchesGiveTheSameModel) {
  if (!testing::HaveColmap()) GTEST_SKIP() << "colmap not found on PATH";
  const SyntheticProblem problem = MakeProblem(4, 600, 0.3);
  std::vector<MappingImage> images;
  for (const auto& [id, image] : problem.gt.Images()) images.push_back({id, image.name, 1, 1.0});
  const auto dir1 = testing::MakeScratchDir();
  const auto dir2 = testing::MakeScratchDir();
  const IncrementalMappingResult first = MapFromDefaultGuess(problem, images, dir1);
  const IncrementalMappingResult second = MapFromDefaultGuess(problem, images, dir2);
  ASSERT_EQ(first.model.Images().size(), second.model.Images().size());
  for (const auto& [id, image] : first.model.Images()) {
    const Rigid3d& other = second.model.GetImage(id).cam_from_world;
    EXPECT_EQ(image.cam_from_world.rotation.coeffs(), other.rotation.coeffs()) << image.name;
    EXPECT_EQ(image.cam_from_world.translation, other.translation) << image.name;
  }
  EXPECT_EQ(first.model.GetCamera(1).params, second.model.GetCamera(1).params);
  std::ifstream log(dir1 / "work" / "colmap.log");
  const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("--Mapper.num_threads 1 "), std::string::npos);
  EXPECT_NE(text.find("--SiftMatching.num_threads 1 "), std::string::npos);
  // COLMAP's own stopping rule for its bundle adjustments unless one is set.
  EXPECT_NE(text.find("--Mapper.ba_local_function_tolerance 0 "), std::string::npos);
  EXPECT_NE(text.find("--Mapper.ba_global_function_tolerance 0 "), std::string::npos);
}

TEST(IncrementalMapping, RetryIntrinsicsTakeTheFirstModelsFocalLengthWithoutDistortion) {
  Reconstruction model;
  Camera mapped = Camera::Create(1, CameraModelId::kSimpleRadial, 3697, 640, 480);
  mapped.params[3] = -2.48;  // Distortion compensating a drifted focal length.
  model.AddCamera(mapped);
  const std::vector<Camera> input = {
      Camera::Create(1, CameraModelId::kSimpleRadial, 768, 640, 480),
      Camera::Create(2, CameraModelId::kSimpleRadial, 384, 320, 240)};  // Not in the model.
  const std::vector<Camera> retry = CamerasForFixedIntrinsicsRetry(input, model);
  ASSERT_EQ(retry.size(), 2u);
  EXPECT_EQ(retry[0].params, (std::vector<double>{3697, 320, 240, 0}));
  // Same focal length relative to the image size as the mapped camera.
  EXPECT_NEAR(retry[1].params[0], 3697.0 / 2.0, 1e-9);
  EXPECT_EQ(retry[1].params[3], 0.0);
  EXPECT_EQ(retry[1].camera_id, 2u);
}

// COLMAP's pair list splits at whitespace; such names must still register.
TEST(IncrementalMapping, RegistersImagesWithSpacesInTheirNames) {
  if (!testing::HaveColmap()) GTEST_SKIP() << "colmap not found on PATH";
  const SyntheticProblem problem = MakeProblem(4, 800, 0.3);
  std::vector<MappingImage> images;
  for (const auto& [id, image] : problem.gt.Images()) {
    images.push_back({id, (id % 2 ? "my photo " : "") + image.name, 1, 1.0});
  }
  const auto dir = testing::MakeScratchDir();
  const IncrementalMappingResult result = MapFromDefaultGuess(problem, images, dir);
  EXPECT_TRUE(result.unregistered_images.empty());
  ASSERT_EQ(result.model.Images().size(), 4u);
  for (const MappingImage& image : images) {
    EXPECT_EQ(result.model.GetImage(image.image_id).name, image.name);
  }
}

TEST(IncrementalMapping, FailsClearlyWhenNothingMatches) {
  if (!testing::HaveColmap()) GTEST_SKIP() << "colmap not found on PATH";
  const Camera guess = Camera::Create(1, CameraModelId::kSimpleRadial, 768, 640, 480);
  std::vector<MappingImage> images{{1, "a.png", 1, 1.0}, {2, "b.png", 1, 1.0}};
  const auto dir = testing::MakeScratchDir();
  try {
    RunIncrementalMapping({}, {guess}, false, images, {}, dir, dir / "work");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("registered no images"), std::string::npos) << e.what();
  }
}

TEST(IncrementalMapping, RejectsBundleAdjustmentSettingsColmapCannotUse) {
  IncrementalMappingOptions options;
  EXPECT_NO_THROW(options.Check());
  options.ba_global_ratio = 0.9;  // Would ask for a global BA after every image and more.
  EXPECT_THROW(options.Check(), Error);
  options = {};
  options.ba_global_max_refinements = 0;
  EXPECT_THROW(options.Check(), Error);
  options = {};
  options.ba_function_tolerance = -1e-6;
  EXPECT_THROW(options.Check(), Error);
}

TEST(IncrementalMapping, MatchBudgetThinsTheLargerPairsToOneCap) {
  // Three images at 2,000 random surface points (sub-pixel positions); the
  // pair (1, 3) sees only 200 of them.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0.0, 600.0);
  std::vector<Eigen::Vector2d> points(2000);
  for (auto& p : points) p = Eigen::Vector2d(u(rng), u(rng) * 0.75);
  std::vector<MappingImage> images;
  for (image_t id = 1; id <= 3; ++id) images.push_back({id, "view" + std::to_string(id), 1, 1.0});
  std::vector<ImagePairCoordinateMatches> pairs;
  for (const auto& [a, b] : {std::pair<image_t, image_t>{1, 2}, {1, 3}, {2, 3}}) {
    ImagePairCoordinateMatches pair{a, b, {}};
    const size_t count = b - a == 2 ? 200 : points.size();
    for (size_t i = 0; i < count; ++i) {
      pair.matches.push_back({points[i], points[i] + Eigen::Vector2d(3.3 * b, 1.7)});
    }
    pairs.push_back(pair);
  }
  const IncrementalMappingOptions unlimited;
  const QuantizedMatches all = QuantizeForColmap(images, pairs, unlimited);
  ASSERT_GT(all.matches[0].size(), 1500u);
  ASSERT_GT(all.matches[2].size(), 1500u);

  // The small pair fits; the two large ones share the rest: 500 each.
  IncrementalMappingOptions budget;
  budget.max_total_matches = all.matches[1].size() + 1000;
  const QuantizedMatches capped = QuantizeForColmap(images, pairs, budget);
  EXPECT_EQ(capped.matches[1], all.matches[1]);
  EXPECT_EQ(capped.keypoints, all.keypoints);  // Same radius: same keypoints.
  for (const size_t p : {0u, 2u}) {
    EXPECT_GT(capped.matches[p].size(), 400u) << p;
    EXPECT_LT(capped.matches[p].size(), 600u) << p;
    for (const auto& match : capped.matches[p]) {
      EXPECT_TRUE(std::ranges::find(all.matches[p], match) != all.matches[p].end());
    }
  }

  IncrementalMappingOptions tiny;  // Far below the pair count: about one match per pair.
  tiny.max_total_matches = 1;
  const QuantizedMatches few = QuantizeForColmap(images, pairs, tiny);
  for (const auto& matches : few.matches) EXPECT_LT(matches.size(), 20u);
}

TEST(ColmapProcess, ReportsVersion) {
  if (!testing::HaveColmap()) GTEST_SKIP() << "colmap not found on PATH";
  EXPECT_EQ(FindColmap().version.substr(0, 3), "3.8");
}

}  // namespace
}  // namespace densesfm
