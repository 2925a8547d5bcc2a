#include "densesfm/eval/model_stats.h"

#include <gtest/gtest.h>

#include "densesfm/eval/eval_json.h"

namespace densesfm {
namespace {

// Four identity-pose images of one camera (f = 100, principal point (50, 50));
// every point sits at (0, 0, 10) and so projects to (50, 50).
Reconstruction MakeModel() {
  Reconstruction model;
  model.AddCamera(Camera::Create(1, CameraModelId::kSimplePinhole, 100.0, 100, 100));
  for (image_t id = 1; id <= 4; ++id) {
    Image image;
    image.image_id = id;
    image.name = "im" + std::to_string(id);
    image.camera_id = 1;
    image.points2D.resize(5);
    for (Point2D& p : image.points2D) p.xy = Eigen::Vector2d(50, 50);
    model.AddImage(image);
  }
  model.GetImage(1).points2D[0].xy = Eigen::Vector2d(53, 54);  // 5 px off.
  const Eigen::Vector3d x(0, 0, 10);
  // Track lengths 2, 2, 3, 4.
  model.AddPoint3D(x, {{1, 0}, {2, 0}});
  model.AddPoint3D(x, {{1, 1}, {3, 0}});
  model.AddPoint3D(x, {{1, 2}, {2, 1}, {3, 1}});
  model.AddPoint3D(x, {{1, 3}, {2, 2}, {3, 2}, {4, 0}});
  return model;
}

TEST(ModelStats, CountsAndTrackLengths) {
  const ModelStatistics stats = ComputeModelStatistics(MakeModel());
  EXPECT_EQ(stats.num_cameras, 1u);
  EXPECT_EQ(stats.num_registered_images, 4u);
  EXPECT_EQ(stats.num_points3D, 4u);
  EXPECT_EQ(stats.num_observations, 11u);
  EXPECT_DOUBLE_EQ(stats.mean_track_length, 2.75);
  EXPECT_DOUBLE_EQ(stats.median_track_length, 2.5);
  EXPECT_EQ(stats.track_length_histogram, (std::map<size_t, size_t>{{2, 2}, {3, 1}, {4, 1}}));
  EXPECT_NEAR(stats.mean_reprojection_error, 5.0 / 11.0, 1e-12);
  EXPECT_DOUBLE_EQ(stats.mean_observations_per_image, 2.75);
  ASSERT_EQ(stats.observations_per_image.size(), 4u);
  const std::vector<size_t> expected = {4, 3, 3, 1};
  for (size_t i = 0; i < 4; ++i) {
    EXPECT_EQ(stats.observations_per_image[i].image_id, i + 1);
    EXPECT_EQ(stats.observations_per_image[i].num_observations, expected[i]);
    EXPECT_EQ(stats.observations_per_image[i].num_points2D, 5u);
  }
  const nlohmann::json j = ToJson(stats);
  EXPECT_EQ(j["num_observations"], 11);
  EXPECT_EQ(j["track_length_histogram"]["2"], 2);
  EXPECT_EQ(j["observations_per_image"][3]["name"], "im4");
}

TEST(ModelStats, OddMedianAndEmptyModel) {
  Reconstruction model = MakeModel();
  model.DeletePoint3D(1);  // Lengths 2, 3, 4.
  EXPECT_DOUBLE_EQ(ComputeModelStatistics(model).median_track_length, 3.0);
  const ModelStatistics empty = ComputeModelStatistics(Reconstruction());
  EXPECT_EQ(empty.num_points3D, 0u);
  EXPECT_EQ(empty.mean_track_length, 0.0);
  EXPECT_EQ(empty.median_track_length, 0.0);
  EXPECT_EQ(empty.mean_observations_per_image, 0.0);
  EXPECT_EQ(empty.mean_reprojection_error, 0.0);
}

}  // namespace
}  // namespace densesfm
