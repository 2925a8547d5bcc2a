#include "densesfm/synth/synthetic_scene.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <functional>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

using Eigen::Vector2d;
using Eigen::Vector3d;

// One default scene shared by the read-only tests (rendering is the slow part).
const SyntheticScene& DefaultScene() {
  static const SyntheticScene scene = GenerateSyntheticScene(SyntheticSceneOptions());
  return scene;
}

bool Project(const SyntheticScene& scene, image_t id, const Vector3d& point, Vector2d* xy,
             double* depth) {
  const Image& image = scene.model().GetImage(id);
  const Vector3d in_cam = image.cam_from_world * point;
  *depth = in_cam.z();
  return scene.model().CameraOf(image).ProjectPoint(in_cam, xy);
}

double GradientEnergy(const cv::Mat& bgr) {
  cv::Mat grey, gx, gy;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  cv::Sobel(grey, gx, CV_64F, 1, 0);
  cv::Sobel(grey, gy, CV_64F, 0, 1);
  return cv::mean(gx.mul(gx) + gy.mul(gy))[0];
}

TEST(SyntheticScene, ModelHasPinholeCamerasLookingAtTheScene) {
  const SyntheticScene& scene = DefaultScene();
  const SyntheticSceneOptions options;
  ASSERT_EQ(scene.model().Images().size(), 6u);
  ASSERT_EQ(scene.views().size(), 6u);
  ASSERT_EQ(scene.model().Cameras().size(), 1u);
  const Camera& camera = scene.model().Cameras().begin()->second;
  EXPECT_EQ(camera.model_id, CameraModelId::kPinhole);
  EXPECT_EQ(camera.width, 320u);
  EXPECT_EQ(camera.height, 240u);
  EXPECT_EQ(camera.FocalLengthX(), options.focal_length);
  EXPECT_EQ(camera.PrincipalPointX(), 160.0);
  EXPECT_EQ(scene.model().GetImage(1).name, "view_000.png");
  EXPECT_EQ(scene.model().GetImage(6).name, "view_005.png");
  for (const auto& [id, image] : scene.model().Images()) {
    EXPECT_NEAR(image.ProjectionCenter().norm(), options.orbit_radius, 0.3);
    // The centre pixel sees the scene (not the sky).
    EXPECT_TRUE(scene.CastRay(id, Vector2d(160, 120)).has_value());
    EXPECT_TRUE(image.points2D.empty());
  }
  // The orbit spans the requested arc (cameras look at the orbit centre).
  const Vector3d a = scene.model().GetImage(1).ViewingDirection();
  const Vector3d b = scene.model().GetImage(6).ViewingDirection();
  const double arc = std::acos(a.head<2>().normalized().dot(b.head<2>().normalized()));
  EXPECT_NEAR(arc * 180.0 / M_PI, options.orbit_arc_degrees, 3.0);
  EXPECT_EQ(scene.gt_points().points.size(), 20000u);
  EXPECT_EQ(scene.gt_points().colors.size(), 20000u);
  EXPECT_EQ(scene.gt_points().normals.size(), 20000u);
}

TEST(SyntheticScene, GtPointsReprojectSubpixelConsistently) {
  const SyntheticScene& scene = DefaultScene();
  int checked = 0, occluded = 0;
  for (size_t p = 0; p < 4000; ++p) {
    const Vector3d& point = scene.gt_points().points[p];
    for (image_t a = 1; a <= 5; ++a) {
      const image_t b = a + 1;
      Vector2d xy_a, xy_b;
      double depth_a, depth_b;
      if (!Project(scene, a, point, &xy_a, &depth_a) || !Project(scene, b, point, &xy_b, &depth_b))
        continue;
      const bool inside = xy_a.x() >= 0 && xy_a.y() >= 0 && xy_a.x() < 320 && xy_a.y() < 240;
      if (!scene.IsVisible(a, point)) {
        occluded += inside ? 1 : 0;
        continue;
      }
      if (!scene.IsVisible(b, point)) continue;
      for (const auto& [id, xy, depth] :
           {std::tuple(a, xy_a, depth_a), std::tuple(b, xy_b, depth_b)}) {
        const std::optional<Vector3d> hit = scene.CastRay(id, xy);
        ASSERT_TRUE(hit.has_value());
        ASSERT_LE((*hit - point).norm(), 1e-6 * depth) << "image " << id << " point " << p;
      }
      ++checked;
    }
  }
  EXPECT_GT(checked, 2000);
  // Some in-frame points are hidden (occluder, objects in front).
  EXPECT_GT(occluded, 100);
}

TEST(SyntheticScene, DepthAtPixelCentreIsCastRayZ) {
  const SyntheticScene& scene = DefaultScene();
  int surface = 0, sky = 0;
  for (const SyntheticView& view : scene.views()) {
    const Image& image = scene.model().GetImage(view.image_id);
    for (int i = 0; i < view.depth.rows; i += 7) {
      for (int j = 0; j < view.depth.cols; j += 5) {
        const float depth = view.depth.at<float>(i, j);
        const std::optional<Vector3d> hit =
            scene.CastRay(view.image_id, Vector2d(j + 0.5, i + 0.5));
        if (!hit) {
          ASSERT_EQ(depth, 0.0f);
          ++sky;
          continue;
        }
        const double z = (image.cam_from_world * *hit).z();
        ASSERT_NEAR(depth, z, 1e-6 * z) << "pixel " << i << "," << j;
        ++surface;
      }
    }
  }
  EXPECT_GT(surface, 10 * std::max(sky, 1));
}

TEST(SyntheticScene, CorrespondenceMatchesProjectedCastRay) {
  const SyntheticScene& scene = DefaultScene();
  int found = 0, missing = 0;
  for (int i = 3; i < 240; i += 11) {
    for (int j = 2; j < 320; j += 9) {
      const Vector2d xy_a(j + 0.25, i + 0.75);
      const std::optional<Vector2d> xy_b = scene.Correspondence(1, 3, xy_a);
      const std::optional<Vector3d> point = scene.CastRay(1, xy_a);
      if (!xy_b) {
        ++missing;
        if (point) {
          EXPECT_FALSE(scene.IsVisible(3, *point));
        }
        continue;
      }
      ASSERT_TRUE(point.has_value());
      Vector2d expected;
      double depth;
      ASSERT_TRUE(Project(scene, 3, *point, &expected, &depth));
      EXPECT_LE((*xy_b - expected).norm(), 1e-9);
      // Round trip: the ray through xy_b hits the same surface point.
      const std::optional<Vector3d> back = scene.CastRay(3, *xy_b);
      ASSERT_TRUE(back.has_value());
      EXPECT_LE((*back - *point).norm(), 1e-6 * depth);
      ++found;
    }
  }
  EXPECT_GT(found, 3 * missing);
  EXPECT_GT(missing, 0);  // The occluder and the image borders hide some pixels.
}

TEST(SyntheticScene, GtPointColoursMatchRenderedPixels) {
  const SyntheticScene& scene = DefaultScene();
  const SyntheticView& view = scene.views()[2];
  std::vector<double> differences;
  for (size_t p = 0; p < scene.gt_points().points.size(); ++p) {
    const Vector3d& point = scene.gt_points().points[p];
    Vector2d xy;
    double depth;
    if (!scene.IsVisible(view.image_id, point) ||
        !Project(scene, view.image_id, point, &xy, &depth))
      continue;
    const cv::Vec3b bgr =
        view.image.at<cv::Vec3b>(static_cast<int>(xy.y()), static_cast<int>(xy.x()));
    const Vector3ub& rgb = scene.gt_points().colors[p];
    differences.push_back(std::abs(bgr[2] - rgb[0]) + std::abs(bgr[1] - rgb[1]) +
                          std::abs(bgr[0] - rgb[2]));
  }
  ASSERT_GT(differences.size(), 1000u);
  std::nth_element(differences.begin(), differences.begin() + differences.size() / 2,
                   differences.end());
  // Box filtering blurs the texture a little; the colours agree otherwise.
  EXPECT_LT(differences[differences.size() / 2], 30.0);
}

SyntheticSceneOptions SmallOptions() {
  SyntheticSceneOptions options;
  options.num_images = 3;
  options.width = 96;
  options.height = 72;
  options.focal_length = 90.0;
  options.num_gt_points = 500;
  return options;
}

bool SameImages(const SyntheticScene& a, const SyntheticScene& b) {
  for (size_t k = 0; k < a.views().size(); ++k) {
    if (cv::norm(a.views()[k].image, b.views()[k].image, cv::NORM_INF) != 0.0) return false;
    if (cv::norm(a.views()[k].depth, b.views()[k].depth, cv::NORM_INF) != 0.0) return false;
  }
  return true;
}

TEST(SyntheticScene, DeterministicFromSeed) {
  SyntheticSceneOptions options = SmallOptions();
  options.noise_sigma = 3.0;
  options.seed = 7;
  const SyntheticScene a = GenerateSyntheticScene(options);
  const SyntheticScene b = GenerateSyntheticScene(options);
  EXPECT_TRUE(SameImages(a, b));
  EXPECT_EQ(a.gt_points().points, b.gt_points().points);
  for (const auto& [id, image] : a.model().Images()) {
    EXPECT_EQ(image.cam_from_world.ToMatrix(), b.model().GetImage(id).cam_from_world.ToMatrix());
  }
  options.seed = 8;
  const SyntheticScene c = GenerateSyntheticScene(options);
  EXPECT_FALSE(SameImages(a, c));
  EXPECT_NE(a.gt_points().points, c.gt_points().points);
  // Noise changes the image but not the depth.
  options.seed = 7;
  options.noise_sigma = 0.0;
  const SyntheticScene d = GenerateSyntheticScene(options);
  const double diff =
      cv::norm(a.views()[0].image, d.views()[0].image, cv::NORM_L2) / std::sqrt(96.0 * 72.0 * 3.0);
  EXPECT_NEAR(diff, 3.0, 0.6);
  EXPECT_EQ(cv::norm(a.views()[0].depth, d.views()[0].depth, cv::NORM_INF), 0.0);
}

TEST(SyntheticScene, LowContrastHasMuchLessGradientEnergy) {
  SyntheticSceneOptions options = SmallOptions();
  options.width = 160;
  options.height = 120;
  options.focal_length = 150.0;
  options.num_images = 2;
  const double strong = GradientEnergy(GenerateSyntheticScene(options).views()[0].image);
  options.texture_contrast = 0.04;
  const SyntheticScene weak_scene = GenerateSyntheticScene(options);
  const double weak = GradientEnergy(weak_scene.views()[0].image);
  options.texture_contrast = 0.0;
  const SyntheticScene flat_scene = GenerateSyntheticScene(options);
  const double flat = GradientEnergy(flat_scene.views()[0].image);
  std::printf("gradient energy: contrast 1: %.1f, 0.04: %.1f, 0: %.1f\n", strong, weak, flat);
  EXPECT_LT(weak, 0.2 * strong);
  EXPECT_LE(flat, weak * 1.01);
  // Even without texture the shading is not flat: the ground varies smoothly.
  cv::Mat grey;
  cv::cvtColor(flat_scene.views()[0].image, grey, cv::COLOR_BGR2GRAY);
  cv::Scalar mean, stddev;
  cv::meanStdDev(grey.rowRange(100, 120), mean, stddev);
  EXPECT_GT(stddev[0], 1.0);
}

TEST(SyntheticScene, ForwardPathMovesAlongTheViewingDirection) {
  SyntheticSceneOptions options = SmallOptions();
  options.camera_path = SyntheticSceneOptions::CameraPath::kForward;
  options.num_images = 4;
  const SyntheticScene scene = GenerateSyntheticScene(options);
  const Image& first = scene.model().GetImage(1);
  const Image& last = scene.model().GetImage(4);
  const Vector3d motion = last.ProjectionCenter() - first.ProjectionCenter();
  EXPECT_NEAR(motion.norm(), options.forward_distance, 0.15);
  EXPECT_GT(motion.normalized().dot(first.ViewingDirection()), 0.99);
  const SyntheticView& view = scene.views()[3];
  EXPECT_LT(cv::mean(view.depth)[0], cv::mean(scene.views()[0].depth)[0]);
}

TEST(SyntheticScene, OccluderCanBeDisabled) {
  SyntheticSceneOptions options = SmallOptions();
  options.num_gt_points = 0;
  const SyntheticScene with = GenerateSyntheticScene(options);
  options.add_occluder = false;
  const SyntheticScene without = GenerateSyntheticScene(options);
  cv::Mat nearer = with.views()[1].depth < without.views()[1].depth - 0.5f;
  EXPECT_GT(cv::countNonZero(nearer), 20);
  EXPECT_TRUE(without.gt_points().points.empty());
}

TEST(SyntheticScene, GeneratesDefaultSceneQuickly) {
  const auto start = std::chrono::steady_clock::now();
  const std::clock_t cpu_start = std::clock();
  const SyntheticScene scene = GenerateSyntheticScene(SyntheticSceneOptions());
  const double cpu_seconds = static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("6 views 320x240 (supersampling 2, 20000 GT points): %.3f s wall, %.3f s CPU\n",
              seconds, cpu_seconds);
  EXPECT_EQ(scene.views().size(), 6u);
  // CPU time (all threads) bounds the wall time on an idle machine and does
  // not fail when other jobs load the shared cores.
  EXPECT_LT(cpu_seconds, 2.0);
}

TEST(SyntheticSceneOptions, CheckRejectsBadValues) {
  EXPECT_NO_THROW(SyntheticSceneOptions().Check());
  const std::vector<std::function<void(SyntheticSceneOptions&)>> bad = {
      [](auto& o) { o.num_images = 0; },
      [](auto& o) { o.width = 0; },
      [](auto& o) { o.height = -4; },
      [](auto& o) { o.focal_length = 0.0; },
      [](auto& o) { o.focal_length = NAN; },
      [](auto& o) { o.orbit_radius = 1.0; },
      [](auto& o) { o.orbit_arc_degrees = 270; },
      [](auto& o) { o.forward_distance = -1; },
      [](auto& o) { o.forward_distance = 4.0; },
      [](auto& o) { o.texture_contrast = 1.5; },
      [](auto& o) { o.texture_contrast = -0.1; },
      [](auto& o) { o.supersampling = 0; },
      [](auto& o) { o.noise_sigma = -1; },
      [](auto& o) { o.num_gt_points = -1; },
  };
  for (size_t k = 0; k < bad.size(); ++k) {
    SyntheticSceneOptions options;
    bad[k](options);
    EXPECT_THROW(options.Check(), Error) << "case " << k;
    EXPECT_THROW(GenerateSyntheticScene(options), Error) << "case " << k;
  }
  try {
    SyntheticSceneOptions options;
    options.supersampling = 0;
    options.Check();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("supersampling"), std::string::npos);
  }
}

TEST(SyntheticScene, UnknownImageIdThrows) {
  const SyntheticScene& scene = DefaultScene();
  EXPECT_THROW(scene.CastRay(99, Vector2d(1, 1)), Error);
  EXPECT_FALSE(scene.IsVisible(1, Vector3d(0, -100, 0)));  // Behind the camera.
}

}  // namespace
}  // namespace densesfm
