#include "densesfm/pipeline/image_list.h"

#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "densesfm/pipeline/camera_setup.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

void WriteImage(const std::filesystem::path& path, int width, int height, int seed) {
  std::filesystem::create_directories(path.parent_path());
  cv::Mat image(height, width, CV_8UC3);
  cv::randu(image, cv::Scalar::all(seed), cv::Scalar::all(255));
  ASSERT_TRUE(cv::imwrite(path.string(), image));
}

TEST(ImageList, SkipsNonImagesCorruptFilesAndDuplicates) {
  const auto dir = testing::MakeScratchDir();
  WriteImage(dir / "b.png", 40, 30, 1);
  WriteImage(dir / "a.png", 40, 30, 2);
  WriteImage(dir / "sub" / "c.jpg", 20, 10, 3);
  std::filesystem::copy_file(dir / "a.png", dir / "a_copy.png");
  std::ofstream(dir / "notes.txt") << "hello";
  std::ofstream(dir / "broken.png") << "not a png";
  WriteImage(dir / "ünïcode name.png", 40, 30, 4);
  const ImageListResult result = ListInputImages(dir);
  ASSERT_EQ(result.images.size(), 4u);
  EXPECT_EQ(result.images[0].name, "a.png");
  EXPECT_EQ(result.images[1].name, "b.png");
  EXPECT_EQ(result.images[2].name, "sub/c.jpg");
  EXPECT_EQ(result.images[2].folder, "sub");
  EXPECT_EQ(result.images[2].width, 20u);
  EXPECT_EQ(result.images[3].name, "ünïcode name.png");
  EXPECT_EQ(result.warnings.size(), 3u);  // Copy, text file, corrupt PNG.
}

TEST(ImageList, SymlinkedFilesKeepTheirNamesInTheFolder) {
  // A folder of links into another folder (as benchmark scripts make) must
  // not name the images by their targets' paths.
  const auto root = testing::MakeScratchDir();
  WriteImage(root / "originals" / "x.png", 40, 30, 5);
  WriteImage(root / "originals" / "y.png", 40, 30, 6);
  std::filesystem::create_directories(root / "links");
  std::filesystem::create_symlink(root / "originals" / "x.png", root / "links" / "first.png");
  std::filesystem::create_symlink("../originals/y.png", root / "links" / "second.png");
  const ImageListResult result = ListInputImages(root / "links");
  ASSERT_EQ(result.images.size(), 2u);
  EXPECT_EQ(result.images[0].name, "first.png");
  EXPECT_EQ(result.images[1].name, "second.png");
  EXPECT_EQ(result.images[0].folder, "");
  EXPECT_TRUE(result.warnings.empty());
}

TEST(ImageList, ErrorsForMissingFolderAndTooFewImages) {
  EXPECT_THROW(ListInputImages("/nonexistent-densesfm-folder"), Error);
  const auto dir = testing::MakeScratchDir();
  try {
    ListInputImages(dir);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("found 0 usable image(s)"), std::string::npos);
  }
  WriteImage(dir / "one.png", 8, 8, 1);
  EXPECT_THROW(ListInputImages(dir), Error);
}

TEST(CameraSetup, SharesPerFolderAndSize) {
  std::vector<ListedImage> images = {
      {"a.png", "", 640, 480}, {"b.png", "", 640, 480}, {"c.png", "", 480, 640},
      {"x/d.png", "x", 640, 480}};
  const CameraSetup setup = SetUpCameras({}, images);
  ASSERT_EQ(setup.cameras.size(), 3u);
  EXPECT_EQ(setup.camera_of_image.at("a.png"), setup.camera_of_image.at("b.png"));
  EXPECT_NE(setup.camera_of_image.at("a.png"), setup.camera_of_image.at("x/d.png"));
  EXPECT_EQ(setup.cameras[0].ModelName(), "SIMPLE_RADIAL");
  EXPECT_DOUBLE_EQ(setup.cameras[0].MeanFocalLength(), 1.2 * 640);
  EXPECT_FALSE(setup.intrinsics_known);
}

TEST(CameraSetup, UserIntrinsicsAndErrors) {
  std::vector<ListedImage> images = {{"a.png", "", 640, 480}, {"b.png", "", 320, 240}};
  CameraSetupOptions options;
  options.camera_model = "PINHOLE";
  options.camera_params = {500, 501, 320, 240};
  options.sharing = CameraSetupOptions::Sharing::kPerImage;
  const CameraSetup setup = SetUpCameras(options, images);
  ASSERT_EQ(setup.cameras.size(), 2u);
  EXPECT_TRUE(setup.intrinsics_known);
  EXPECT_DOUBLE_EQ(setup.cameras[1].FocalLengthY(), 501);
  options.sharing = CameraSetupOptions::Sharing::kSingle;
  EXPECT_THROW(SetUpCameras(options, images), Error);  // Two sizes.
  options.camera_params = {500, 320, 240};
  EXPECT_THROW(SetUpCameras(options, images), Error);  // Wrong count.
  options.camera_model = "FOO";
  EXPECT_THROW(SetUpCameras(options, images), Error);
}

}  // namespace
}  // namespace densesfm
