#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "densesfm/io/colmap_model.h"
#include "densesfm/io/ply.h"
#include "densesfm/synth/depth_map.h"
#include "densesfm/synth/synthetic_scene.h"
#include "densesfm/testing/testing.h"

namespace densesfm {
namespace {

TEST(SyntheticSceneWrite, WritesImagesDepthModelAndPoints) {
  SyntheticSceneOptions options;
  options.num_images = 3;
  options.width = 80;
  options.height = 60;
  options.focal_length = 75.0;
  options.num_gt_points = 300;
  const SyntheticScene scene = GenerateSyntheticScene(options);
  const auto dir = testing::MakeScratchDir() / "scene";
  scene.Write(dir);

  for (const SyntheticView& view : scene.views()) {
    const std::string& name = scene.model().GetImage(view.image_id).name;
    const cv::Mat image = cv::imread((dir / "images" / name).string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(image.empty()) << name;
    EXPECT_EQ(cv::norm(image, view.image, cv::NORM_INF), 0.0);  // PNG is lossless.
    const cv::Mat depth = ReadColmapDepthMap(dir / "depth" / (name + ".bin"));
    EXPECT_EQ(cv::norm(depth, view.depth, cv::NORM_INF), 0.0);
  }

  const Reconstruction model = ReadColmapModel(dir / "sparse");
  ASSERT_EQ(model.Images().size(), 3u);
  for (const auto& [id, image] : scene.model().Images()) {
    const Image& read = model.GetImage(id);
    EXPECT_EQ(read.name, image.name);
    EXPECT_TRUE(read.cam_from_world.ToMatrix().isApprox(image.cam_from_world.ToMatrix(), 1e-12));
  }
  EXPECT_EQ(model.Cameras().begin()->second.model_id, CameraModelId::kPinhole);
  EXPECT_TRUE(model.Points3D().empty());

  const PointCloud cloud = ReadPly(dir / "gt-points.ply");
  ASSERT_EQ(cloud.points.size(), 300u);
  EXPECT_EQ(cloud.colors, scene.gt_points().colors);
  EXPECT_LE((cloud.points[0] - scene.gt_points().points[0]).norm(), 1e-5);
}

}  // namespace
}  // namespace densesfm
