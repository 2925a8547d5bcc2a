#include "densesfm/pipeline/image_list.h"

#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "densesfm/pipeline/camera_setup.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/atomic_file.h"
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

// Overwrites the first SOF0 segment's size fields of a baseline JPEG.
void SetJpegSize(std::string* jpeg, int width, int height) {
  const size_t sof = jpeg->find("\xFF\xC0");
  ASSERT_NE(sof, std::string::npos);
  (*jpeg)[sof + 5] = static_cast<char>(height >> 8);
  (*jpeg)[sof + 6] = static_cast<char>(height & 0xFF);
  (*jpeg)[sof + 7] = static_cast<char>(width >> 8);
  (*jpeg)[sof + 8] = static_cast<char>(width & 0xFF);
}

TEST(ImageList, SkipsTruncatedAndOversizedJpegsNamingThem) {
  const auto dir = testing::MakeScratchDir();
  WriteImage(dir / "good.jpg", 64, 48, 1);
  WriteImage(dir / "other.jpg", 64, 48, 2);
  const std::string jpeg = ReadFileToString(dir / "good.jpg");
  // libjpeg decodes a truncated file without an error (the rest turns grey).
  WriteFileAtomically(dir / "cut.jpg", jpeg.substr(0, jpeg.size() * 85 / 100));
  // A header claiming 60000 x 60000 pixels makes OpenCV throw, not fail.
  std::string huge = jpeg;
  SetJpegSize(&huge, 60000, 60000);
  WriteFileAtomically(dir / "huge.jpg", huge);
  const ImageListResult result = ListInputImages(dir);
  ASSERT_EQ(result.images.size(), 2u);
  EXPECT_EQ(result.images[0].name, "good.jpg");
  EXPECT_NE(result.images[0].content_hash, result.images[1].content_hash);
  ASSERT_EQ(result.warnings.size(), 2u);
  EXPECT_EQ(result.warnings[0], "cut.jpg: JPEG truncated: ends inside compressed data, skipped");
  EXPECT_EQ(result.warnings[1].rfind("huge.jpg: cannot decode (", 0), 0u) << result.warnings[1];
}

TEST(ImageList, KeepsTheShortestNameOfIdenticalCopies) {
  const auto dir = testing::MakeScratchDir();
  WriteImage(dir / "017.png", 40, 30, 1);
  WriteImage(dir / "018.png", 40, 30, 2);
  // Sorted before the original (' ' < '.'), but the original keeps its place.
  std::filesystem::copy_file(dir / "017.png", dir / "017 copy.png");
  const ImageListResult result = ListInputImages(dir);
  ASSERT_EQ(result.images.size(), 2u);
  EXPECT_EQ(result.images[0].name, "017.png");
  ASSERT_EQ(result.warnings.size(), 1u);
  EXPECT_EQ(result.warnings[0], "017 copy.png: identical to 017.png, skipped as a duplicate");
}

TEST(ImageList, TooFewImagesErrorNamesWhatWasSkipped) {
  const auto dir = testing::MakeScratchDir();
  WriteImage(dir / "a.png", 40, 30, 1);
  WriteFileAtomically(dir / "b.png", "garbage");
  try {
    ListInputImages(dir);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("found 1 usable image(s), need at least 2 (1 file(s) "
                                         "skipped; first: b.png: unreadable or corrupt image, "
                                         "skipped)"),
              std::string::npos)
        << e.what();
  }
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
  std::vector<ListedImage> images = {{"a.png", "", 640, 480},
                                     {"b.png", "", 640, 480},
                                     {"c.png", "", 480, 640},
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
