#include "densesfm/sfm/image_registration.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <set>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "densesfm/testing/testing.h"

namespace densesfm {
namespace {

constexpr image_t kNewImage = 4;

Rigid3d PoseOnArc(int i) {
  const double angle = 0.25 * (i - 2);
  return LookAt(Eigen::Vector3d(6.0 * std::sin(angle), -6.0 * std::cos(angle), 0.2 * i),
                Eigen::Vector3d::Zero());
}

struct Problem {
  Reconstruction model;  // Images 1-3 with two-view tracks; image 4 left out.
  Rigid3d new_pose;
  std::vector<ImagePairCoordinateMatches> pairs;
};

// 300 points seen by images 1-4; the model holds tracks over images 1 and 2
// only (keypoints displaced by `keypoint_shift` px, as refinement would), and
// image 4 matches image 1 (and, with wrong matches mixed in, image 3).
Problem MakeProblem(double keypoint_shift, double outlier_fraction, bool split_tracks = false) {
  Problem p;
  p.model.AddCamera(Camera::Create(1, CameraModelId::kSimpleRadial, 600.0, 800, 600));
  p.model.GetCamera(1).params[3] = -0.03;
  for (int i = 1; i <= 3; ++i) {
    Image image;
    image.image_id = static_cast<image_t>(i);
    image.name = "img" + std::to_string(i);
    image.camera_id = 1;
    image.cam_from_world = PoseOnArc(i);
    p.model.AddImage(image);
  }
  p.new_pose = PoseOnArc(static_cast<int>(kNewImage));
  const Camera& camera = p.model.GetCamera(1);
  auto project = [&](const Rigid3d& pose, const Eigen::Vector3d& xyz) {
    return camera.ImgFromCam((pose * xyz).hnormalized());
  };
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> uniform(-1.5, 1.5);
  std::uniform_real_distribution<double> pixel(0.0, 600.0);
  std::bernoulli_distribution outlier(outlier_fraction);
  ImagePairCoordinateMatches to_first{1, kNewImage, {}};
  ImagePairCoordinateMatches to_third{kNewImage, 3, {}};
  for (int n = 0; n < 300; ++n) {
    const Eigen::Vector3d xyz(uniform(rng), uniform(rng), uniform(rng));
    std::vector<TrackElement> track;
    for (const image_t id : {image_t{1}, image_t{2}}) {
      Image& image = p.model.GetImage(id);
      Point2D kp;
      kp.xy = project(image.cam_from_world, xyz) + Eigen::Vector2d(keypoint_shift, 0.0);
      image.points2D.push_back(kp);
      track.push_back({id, static_cast<point2D_t>(image.points2D.size() - 1)});
    }
    p.model.AddPoint3D(xyz, track);
    if (split_tracks) {  // The same surface point again, as a track of its own in image 3.
      Image& third = p.model.GetImage(3);
      Point2D kp;
      kp.xy = project(third.cam_from_world, xyz);
      third.points2D.push_back(kp);
      p.model.AddPoint3D(xyz, {{3, static_cast<point2D_t>(third.points2D.size() - 1)}});
    }
    const Eigen::Vector2d in_new = project(p.new_pose, xyz);
    to_first.matches.push_back({project(PoseOnArc(1), xyz), in_new});
    // Without split tracks image 3 has no keypoints: its matches link nothing.
    to_third.matches.push_back({in_new, project(PoseOnArc(3), xyz)});
    if (outlier(rng))
      to_first.matches.push_back({project(PoseOnArc(1), xyz), {pixel(rng), pixel(rng)}});
  }
  p.pairs = {to_first, to_third};
  return p;
}

TEST(ImageRegistration, RecoversThePoseAndLinksTheTracks) {
  Problem p = MakeProblem(/*keypoint_shift=*/1.0, /*outlier_fraction=*/0.3);
  const ImageRegistrationSummary summary =
      RegisterImages({}, {{kNewImage, "img4", 1}}, p.pairs, &p.model);
  ASSERT_EQ(summary.registered, std::vector<std::string>{"img4"}) << summary.Report();
  const Image& image = p.model.GetImage(kNewImage);
  const double angle_deg =
      image.cam_from_world.rotation.angularDistance(p.new_pose.rotation) * 180.0 / M_PI;
  EXPECT_LT(angle_deg, 0.05);
  EXPECT_LT((image.cam_from_world.translation - p.new_pose.translation).norm(), 0.01);
  // Points gain one observation in the new image; wrong matches are dropped.
  // A few points lose theirs to a neighbour's keypoint nearer than their own
  // shifted one (the lookup takes the nearest), as on real models.
  EXPECT_GE(summary.num_observations_added, 290u);
  EXPECT_EQ(image.points2D.size(), summary.num_observations_added);
  std::vector<double> errors;
  for (const auto& [id, point] : p.model.Points3D()) {
    ASSERT_LE(point.track.size(), 3u);
    if (point.track.size() < 3) continue;
    EXPECT_EQ(point.track.back().image_id, kNewImage);
    errors.push_back(p.model.ReprojectionError(point, point.track.back()));
  }
  // The least-squares pose refinement is not robust: the few wrong links left
  // within 4 px pull it by hundredths of a pixel (the refiner's robust BA
  // that follows removes them).
  std::sort(errors.begin(), errors.end());
  EXPECT_LT(errors[errors.size() / 2], 0.05);
  EXPECT_LT(errors.back(), 4.0);
}

// A pixel of the new image that reaches two points (a split track, through
// images 1 and 3) becomes one keypoint of one of them, never two.
TEST(ImageRegistration, OneKeypointPerPixelWhenTracksAreSplit) {
  Problem p = MakeProblem(0.0, 0.0, /*split_tracks=*/true);
  const ImageRegistrationSummary summary =
      RegisterImages({}, {{kNewImage, "img4", 1}}, p.pairs, &p.model);
  ASSERT_EQ(summary.registered.size(), 1u) << summary.Report();
  const Image& image = p.model.GetImage(kNewImage);
  EXPECT_EQ(image.points2D.size(), 300u);
  EXPECT_EQ(summary.num_observations_added, 300u);
  std::set<std::pair<double, double>> pixels;
  for (const Point2D& kp : image.points2D) {
    EXPECT_TRUE(kp.HasPoint3D());
    pixels.emplace(kp.xy.x(), kp.xy.y());
  }
  EXPECT_EQ(pixels.size(), image.points2D.size());
  EXPECT_NO_THROW(p.model.Validate("registered model"));
}

// A pose the caller's check doubts is taken out again, the model as before.
TEST(ImageRegistration, APoseTheCheckDoubtsIsTakenOutAgain) {
  Problem p = MakeProblem(0.0, 0.0);
  const size_t observations = p.model.NumObservations();
  int calls = 0;
  const RegistrationCheck doubt = [&](const UnregisteredImage& image, const Reconstruction& m) {
    ++calls;
    EXPECT_GT(m.GetImage(image.image_id).NumPoints3D(), 0u);  // Linked when asked.
    return std::string("looks wrong");
  };
  const ImageRegistrationSummary summary =
      RegisterImages({}, {{kNewImage, "img4", 1}}, p.pairs, &p.model, doubt);
  EXPECT_TRUE(summary.registered.empty());
  EXPECT_EQ(summary.failed, std::vector<std::string>{"img4: looks wrong"});
  EXPECT_EQ(summary.num_observations_added, 0u);
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(p.model.Images().find(kNewImage), nullptr);
  EXPECT_EQ(p.model.NumObservations(), observations);
  EXPECT_NO_THROW(p.model.Validate("model after the check"));
}

TEST(ImageRegistration, FailsWithAReasonInsteadOfAddingABadPose) {
  Problem p = MakeProblem(0.0, 0.0);
  p.pairs[0].matches.resize(20);  // Too few correspondences.
  const ImageRegistrationSummary few =
      RegisterImages({}, {{kNewImage, "img4", 1}}, p.pairs, &p.model);
  EXPECT_TRUE(few.registered.empty());
  ASSERT_EQ(few.failed.size(), 1u);
  EXPECT_NE(few.failed[0].find("img4: 20 2D-3D correspondences"), std::string::npos);
  EXPECT_FALSE(p.model.Images().contains(kNewImage));

  // Random matches: no pose has enough inliers.
  Problem noise = MakeProblem(0.0, 0.0);
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> pixel(0.0, 600.0);
  for (CoordinateMatch& m : noise.pairs[0].matches) m.xy2 = {pixel(rng), pixel(rng)};
  const ImageRegistrationSummary random =
      RegisterImages({}, {{kNewImage, "img4", 1}}, noise.pairs, &noise.model);
  EXPECT_TRUE(random.registered.empty()) << random.Report();
  EXPECT_FALSE(noise.model.Images().contains(kNewImage));

  // A camera that is not in the model.
  const ImageRegistrationSummary no_camera =
      RegisterImages({}, {{kNewImage, "img4", 2}}, p.pairs, &p.model);
  ASSERT_EQ(no_camera.failed.size(), 1u);
  EXPECT_NE(no_camera.failed[0].find("no intrinsics"), std::string::npos);
}

}  // namespace
}  // namespace densesfm
