#include "densesfm/pipeline/reregistration.h"

#include <gtest/gtest.h>

namespace densesfm {
namespace {

// Which camera a missing image gets, and that every missing image is tried
// under a fresh id (no matches here, so each fails with its reason).
TEST(Reregistration, MissingImagesTakeTheCameraOfTheirFolderAndSize) {
  Reconstruction model;
  model.AddCamera(Camera::Create(1, CameraModelId::kSimpleRadial, 500, 640, 480));
  model.AddCamera(Camera::Create(2, CameraModelId::kSimpleRadial, 900, 1200, 800));
  Image a;
  a.image_id = 5;
  a.name = "left/a.png";
  a.camera_id = 1;
  model.AddImage(a);
  Image b = a;
  b.image_id = 7;
  b.name = "right/b.png";
  b.camera_id = 2;
  model.AddImage(b);
  const std::vector<ListedImage> listed = {{"left/a.png", "left", 640, 480},
                                           {"left/c.png", "left", 640, 480},
                                           {"right/b.png", "right", 1200, 800},
                                           {"other/d.png", "other", 320, 240},
                                           // Camera 1's size, but in the folder of camera 2.
                                           {"right/e.png", "right", 640, 480}};
  int loads = 0;
  const auto no_matches = [&loads] {
    ++loads;
    return std::vector<PairMatches>{};
  };
  const ImageRegistrationSummary summary =
      ReregisterMissingImages({}, {}, listed, no_matches, &model);
  EXPECT_EQ(loads, 1);
  EXPECT_EQ(summary.num_candidates, 3u);
  EXPECT_TRUE(summary.registered.empty());
  ASSERT_EQ(summary.failed.size(), 3u);
  EXPECT_EQ(summary.failed[0], "left/c.png: 0 2D-3D correspondences (need 30)");
  EXPECT_EQ(summary.failed[1], "other/d.png: its camera has no intrinsics in the model");
  EXPECT_EQ(summary.failed[2], "right/e.png: its camera has no intrinsics in the model");
  EXPECT_EQ(model.Images().size(), 2u);
  // Nothing missing: nothing to do.
  const std::vector<ListedImage> complete = {listed[0], listed[2]};
  EXPECT_EQ(ReregisterMissingImages({}, {}, complete, no_matches, &model).num_candidates, 0u);
  EXPECT_EQ(loads, 1);  // The store is not read when nothing is missing.
}

}  // namespace
}  // namespace densesfm
