#include "densesfm/pipeline/exif_focal.h"

#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <string>

#include <exiv2/exiv2.hpp>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "densesfm/pipeline/camera_setup.h"
#include "densesfm/pipeline/image_list.h"
#include "densesfm/testing/testing.h"

namespace densesfm {
namespace {

namespace fs = std::filesystem;

// A small random JPEG as OpenCV writes it (no EXIF), then the tags `fill`
// sets written into it by Exiv2.
void WriteExifTestJpeg(const fs::path& path, int width, int height, int seed,
                       const std::function<void(Exiv2::ExifData&)>& fill = {}) {
  fs::create_directories(path.parent_path());
  cv::Mat image(height, width, CV_8UC3);
  cv::randu(image, cv::Scalar::all(seed), cv::Scalar::all(255));
  ASSERT_TRUE(cv::imwrite(path.string(), image));
  if (!fill) return;
  Exiv2::Image::AutoPtr file = Exiv2::ImageFactory::open(path.string());
  file->readMetadata();
  fill(file->exifData());
  file->writeMetadata();
}

std::string ReadExifTestBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void WriteExifTestBytes(const fs::path& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

// The JPEG with an APP1 segment right after the start marker.
std::string WithApp1Segment(const std::string& jpeg, const std::string& payload) {
  const size_t length = payload.size() + 2;
  std::string segment = "\xFF\xE1";
  segment += static_cast<char>((length >> 8) & 0xFF);
  segment += static_cast<char>(length & 0xFF);
  segment += payload;
  return jpeg.substr(0, 2) + segment + jpeg.substr(2);
}

const CameraFocalPrior& PriorOf(const CameraSetup& setup, const std::string& name) {
  return setup.focal_priors.at(setup.camera_of_image.at(name) - 1);
}

TEST(ExifFocal, FocalLengthIn35mmFilmComesFirst) {
  const fs::path dir = testing::MakeScratchDir();
  WriteExifTestJpeg(dir / "a.jpg", 64, 48, 1, [](Exiv2::ExifData& exif) {
    exif["Exif.Image.Make"] = "Canon";
    exif["Exif.Image.Model"] = "Canon EOS 5D Mark III";
    exif["Exif.Photo.FocalLength"] = Exiv2::URational(24, 1);
    exif["Exif.Photo.FocalLengthIn35mmFilm"] = uint16_t{50};
  });
  const ExifFocalTags tags = ReadExifFocalTags(ReadExifTestBytes(dir / "a.jpg"));
  EXPECT_EQ(tags.make, "Canon");
  EXPECT_EQ(tags.model, "Canon EOS 5D Mark III");
  EXPECT_DOUBLE_EQ(tags.focal_length_mm, 24.0);
  EXPECT_DOUBLE_EQ(tags.focal_length_35mm, 50.0);
  EXPECT_TRUE(tags.problem.empty()) << tags.problem;
  const auto guess = ExifFocalGuess(tags, 64, 48);
  ASSERT_TRUE(guess);
  EXPECT_EQ(guess->source, FocalSource::kExif35mm);
  EXPECT_DOUBLE_EQ(guess->focal_px, 50.0 / 36.0 * 64.0);
  // Portrait: the longer side counts.
  EXPECT_DOUBLE_EQ(ExifFocalGuess(tags, 48, 64)->focal_px, 50.0 / 36.0 * 64.0);
}

TEST(ExifFocal, FocalLengthInMillimetresUsesTheSensorTable) {
  const fs::path dir = testing::MakeScratchDir();
  WriteExifTestJpeg(dir / "nikon.jpg", 64, 48, 1, [](Exiv2::ExifData& exif) {
    exif["Exif.Image.Make"] = "NIKON CORPORATION";
    exif["Exif.Image.Model"] = "NIKON D750";
    exif["Exif.Photo.FocalLength"] = Exiv2::URational(35, 1);
  });
  // Focal length given, camera not in the table: no EXIF guess.
  WriteExifTestJpeg(dir / "unknown.jpg", 64, 48, 2, [](Exiv2::ExifData& exif) {
    exif["Exif.Image.Make"] = "Acme";
    exif["Exif.Image.Model"] = "Prototype 1";
    exif["Exif.Photo.FocalLength"] = Exiv2::URational(35, 1);
  });
  const auto nikon =
      ExifFocalGuess(ReadExifFocalTags(ReadExifTestBytes(dir / "nikon.jpg")), 64, 48);
  ASSERT_TRUE(nikon);
  EXPECT_EQ(nikon->source, FocalSource::kExifSensorTable);
  EXPECT_DOUBLE_EQ(nikon->focal_px, 35.0 / 35.9 * 64.0);
  EXPECT_FALSE(ExifFocalGuess(ReadExifFocalTags(ReadExifTestBytes(dir / "unknown.jpg")), 64, 48));
}

// Make and Model are arbitrary bytes; they are kept as printable ASCII, since
// they are written into JSON files.
TEST(ExifFocal, DeviceNamesArePrintable) {
  const fs::path dir = testing::MakeScratchDir();
  WriteExifTestJpeg(dir / "a.jpg", 64, 48, 1, [](Exiv2::ExifData& exif) {
    exif["Exif.Image.Make"] = std::string("  Ca\xFFnon\x01  ");
    exif["Exif.Image.Model"] = std::string("EOS\tR");
  });
  const ExifFocalTags tags = ReadExifFocalTags(ReadExifTestBytes(dir / "a.jpg"));
  EXPECT_EQ(tags.make, "Ca?non?");
  EXPECT_EQ(tags.model, "EOS?R");
}

TEST(ExifFocal, SensorTableIgnoresCaseBlanksAndTheRepeatedMake) {
  EXPECT_EQ(SensorWidthMm("Canon", "Canon EOS 5D Mark III"), 36.0);
  EXPECT_EQ(SensorWidthMm("CANON", "eos 5d mark iii"), 36.0);
  EXPECT_EQ(SensorWidthMm("NIKON CORPORATION", "NIKON D750"), 35.9);
  EXPECT_EQ(SensorWidthMm("SONY", "ILCE-7M3"), 35.6);
  EXPECT_EQ(SensorWidthMm("SONY", "ILCE 7M3"), 35.6);
  EXPECT_FALSE(SensorWidthMm("SONY", "ILCE-7M9"));
  EXPECT_FALSE(SensorWidthMm("Nikon", "EOS 5D"));  // The model of another make.
  EXPECT_FALSE(SensorWidthMm("", "D750"));
}

TEST(ExifFocal, ImplausibleOrMissingValuesGiveNoGuess) {
  ExifFocalTags tags;
  EXPECT_FALSE(ExifFocalGuess(tags, 64, 48));
  tags.focal_length_35mm = 65535;  // A garbled tag: 2800 times the image width.
  EXPECT_FALSE(ExifFocalGuess(tags, 64, 48));
  tags.focal_length_35mm = 0;
  tags.make = "Canon";
  tags.model = "EOS 6D";
  tags.focal_length_mm = 35;
  EXPECT_TRUE(ExifFocalGuess(tags, 64, 48));
  EXPECT_FALSE(ExifFocalGuess(tags, 0, 0));
}

TEST(ExifFocal, CamerasStartFromTheExifFocalLengthAndRecordItsSource) {
  const fs::path dir = testing::MakeScratchDir();
  // Folder "exif35": the first photo has no EXIF, the second one does; they
  // share a camera, which takes the second one's focal length.
  WriteExifTestJpeg(dir / "exif35" / "1.jpg", 64, 48, 1);
  WriteExifTestJpeg(dir / "exif35" / "2.jpg", 64, 48, 2, [](Exiv2::ExifData& exif) {
    exif["Exif.Photo.FocalLengthIn35mmFilm"] = uint16_t{28};
  });
  WriteExifTestJpeg(dir / "table" / "1.jpg", 64, 48, 3, [](Exiv2::ExifData& exif) {
    exif["Exif.Image.Make"] = "SONY";
    exif["Exif.Image.Model"] = "ILCE-6000";
    exif["Exif.Photo.FocalLength"] = Exiv2::URational(16, 1);
  });
  WriteExifTestJpeg(dir / "plain" / "1.jpg", 64, 48, 4);
  ASSERT_TRUE(cv::imwrite((dir / "plain" / "2.png").string(),
                          cv::Mat(48, 64, CV_8UC3, cv::Scalar(9, 99, 199))));
  const ImageListResult listing = ListInputImages(dir);
  ASSERT_EQ(listing.images.size(), 5u);
  EXPECT_TRUE(listing.warnings.empty());
  CameraSetupOptions options;
  options.sharing = CameraSetupOptions::Sharing::kPerImage;
  const CameraSetup per_image = SetUpCameras(options, listing.images);
  EXPECT_EQ(PriorOf(per_image, "exif35/1.jpg").source, FocalSource::kDefault);
  EXPECT_EQ(PriorOf(per_image, "exif35/2.jpg").source, FocalSource::kExif35mm);

  const CameraSetup setup = SetUpCameras({}, listing.images);
  ASSERT_EQ(setup.cameras.size(), 3u);
  ASSERT_EQ(setup.focal_priors.size(), 3u);
  const CameraFocalPrior& exif35 = PriorOf(setup, "exif35/1.jpg");
  EXPECT_EQ(exif35.source, FocalSource::kExif35mm);
  EXPECT_EQ(exif35.image, "exif35/2.jpg");
  EXPECT_EQ(exif35.num_images, 2u);
  EXPECT_DOUBLE_EQ(exif35.focal_px, 28.0 / 36.0 * 64.0);
  const Camera& exif35_camera = setup.cameras[setup.camera_of_image.at("exif35/1.jpg") - 1];
  EXPECT_DOUBLE_EQ(exif35_camera.MeanFocalLength(), 28.0 / 36.0 * 64.0);
  const CameraFocalPrior& table = PriorOf(setup, "table/1.jpg");
  EXPECT_EQ(table.source, FocalSource::kExifSensorTable);
  EXPECT_DOUBLE_EQ(table.focal_px, 16.0 / 23.5 * 64.0);
  EXPECT_EQ(table.make, "SONY");
  EXPECT_NE(table.Report().find("from exif-mm+sensor-table (table/1.jpg, SONY ILCE-6000)"),
            std::string::npos)
      << table.Report();
  // No EXIF (a JPEG without it, a PNG): COLMAP's default guess.
  const CameraFocalPrior& plain = PriorOf(setup, "plain/1.jpg");
  EXPECT_EQ(plain.source, FocalSource::kDefault);
  EXPECT_DOUBLE_EQ(plain.focal_px, 1.2 * 64.0);
  EXPECT_STREQ(FocalSourceName(plain.source), "default");

  // Given parameters override EXIF.
  options = {};
  options.camera_model = "PINHOLE";
  options.camera_params = {70.5, 71.5, 32, 24};
  const CameraSetup given = SetUpCameras(options, listing.images);
  for (const CameraFocalPrior& prior : given.focal_priors) {
    EXPECT_EQ(prior.source, FocalSource::kCameraParams);
    EXPECT_DOUBLE_EQ(prior.focal_px, 71.0);
  }
  for (const Camera& camera : given.cameras) EXPECT_EQ(camera.params, options.camera_params);
}

TEST(ExifFocal, CorruptExifFallsBackToTheDefaultGuess) {
  const fs::path dir = testing::MakeScratchDir();
  WriteExifTestJpeg(dir / "clean.jpg", 64, 48, 1);
  const std::string jpeg = ReadExifTestBytes(dir / "clean.jpg");
  // A TIFF header whose first directory lies far beyond the segment.
  WriteExifTestBytes(dir / "bad_offset.jpg",
                     WithApp1Segment(jpeg, std::string("Exif\0\0II*\0\xF0\xFF\xFF\x7F", 14) +
                                               std::string(40, '\x5A')));
  // A directory claiming 65535 entries in a few bytes.
  WriteExifTestBytes(dir / "bad_count.jpg",
                     WithApp1Segment(jpeg, std::string("Exif\0\0II*\0\x08\0\0\0\xFF\xFF", 16) +
                                               std::string(12, '\x01')));
  // Not an EXIF block at all.
  WriteExifTestBytes(dir / "garbage.jpg",
                     WithApp1Segment(jpeg, std::string("Exif\0\0", 6) + std::string(30, '\xAB')));
  for (const char* name : {"bad_offset.jpg", "bad_count.jpg", "garbage.jpg"}) {
    SCOPED_TRACE(name);
    ExifFocalTags tags;
    ASSERT_NO_THROW(tags = ReadExifFocalTags(ReadExifTestBytes(dir / name)));
    EXPECT_FALSE(ExifFocalGuess(tags, 64, 48));
  }
  // Bytes that claim to be a JPEG with an EXIF segment and end inside it:
  // Exiv2 throws, the reader reports it.
  const ExifFocalTags truncated =
      ReadExifFocalTags(std::string("\xFF\xD8\xFF\xE1\x40\x00Exif\0\0II*\0", 16));
  EXPECT_FALSE(truncated.problem.empty());
  EXPECT_EQ(truncated.focal_length_35mm, 0.0);
  EXPECT_FALSE(ExifFocalGuess(truncated, 64, 48));
  // No bytes at all: no type, no EXIF, no problem.
  EXPECT_TRUE(ReadExifFocalTags("").problem.empty());

  // The photos still decode and get the default guess.
  const ImageListResult listing = ListInputImages(dir);
  ASSERT_EQ(listing.images.size(), 4u);
  CameraSetupOptions options;
  options.sharing = CameraSetupOptions::Sharing::kPerImage;
  const CameraSetup setup = SetUpCameras(options, listing.images);
  for (const CameraFocalPrior& prior : setup.focal_priors) {
    EXPECT_EQ(prior.source, FocalSource::kDefault) << prior.image;
    EXPECT_DOUBLE_EQ(prior.focal_px, 1.2 * 64.0);
  }
}

}  // namespace
}  // namespace densesfm
