#include <gtest/gtest.h>

#include "densesfm/io/colmap_model.h"
#include "densesfm/io/io_test_util.h"
#include "densesfm/testing/testing.h"

namespace densesfm {
namespace {

using io_testing::ExpectErrorContains;
using io_testing::ReadBytes;
using io_testing::WriteBytes;

constexpr const char* kCameras =
    "# Camera list\n"
    "1 SIMPLE_PINHOLE 100 80 50 50 40\n"
    "\n"
    "2 PINHOLE 200 100 150.5 151 100 50\r\n";
constexpr const char* kImages =
    "# Image list\n"
    "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
    "5 1 0 0 0 0 0 0 1 a.png\n"
    "2 3 3 7 8 -1\n"
    "6 0.5 0.5 0.5 0.5 1e-3 +2 -3 2 sub/b.png\n"
    "\n"
    "9 1 0 0 0 0 0 1 2 c.png\n"
    "4 5 -1 1 2 3\n";
constexpr const char* kPoints =
    "# 3D point list\n"
    "3 0.25 -0.5 4 10 20 30 0.75 5 0 9 1\n";

class ColmapText : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = testing::MakeScratchDir(); }
  void WriteModel(const std::string& cameras, const std::string& images,
                  const std::string& points) {
    WriteBytes(dir_ / "cameras.txt", cameras);
    WriteBytes(dir_ / "images.txt", images);
    WriteBytes(dir_ / "points3D.txt", points);
  }
  void ExpectError(const std::vector<std::string>& parts) {
    ExpectErrorContains([&] { ReadColmapModelText(dir_); }, parts);
  }
  std::filesystem::path dir_;
};

TEST_F(ColmapText, ParsesCommentsBlankLinesCrlfAndEmptyPoints2D) {
  WriteModel(kCameras, kImages, kPoints);
  const Reconstruction rec = ReadColmapModelText(dir_);
  ASSERT_EQ(rec.Cameras().size(), 2u);
  EXPECT_EQ(rec.GetCamera(2).params, (std::vector<double>{150.5, 151, 100, 50}));
  EXPECT_EQ(rec.GetCamera(1).model_id, CameraModelId::kSimplePinhole);
  ASSERT_EQ(rec.Images().size(), 3u);
  EXPECT_EQ(rec.Images().InsertionOrder(), (std::vector<image_t>{5, 6, 9}));
  EXPECT_EQ(rec.GetImage(6).name, "sub/b.png");
  EXPECT_TRUE(rec.GetImage(6).points2D.empty());
  EXPECT_EQ(rec.GetImage(6).cam_from_world.translation, Eigen::Vector3d(1e-3, 2, -3));
  ASSERT_EQ(rec.GetImage(5).points2D.size(), 2u);
  EXPECT_EQ(rec.GetImage(5).points2D[0].xy, Eigen::Vector2d(2, 3));
  EXPECT_EQ(rec.GetImage(5).points2D[0].point3D_id, 3u);
  EXPECT_EQ(rec.GetImage(5).points2D[1].xy, Eigen::Vector2d(7, 8));
  EXPECT_FALSE(rec.GetImage(5).points2D[1].HasPoint3D());
  EXPECT_EQ(rec.GetImage(9).points2D[1].point3D_id, 3u);
  const Point3D& p = rec.GetPoint3D(3);
  EXPECT_EQ(p.xyz, Eigen::Vector3d(0.25, -0.5, 4));
  EXPECT_EQ(p.color, Vector3ub(10, 20, 30));
  EXPECT_EQ(p.error, 0.75);
  EXPECT_EQ(p.track, (std::vector<TrackElement>{{5, 0}, {9, 1}}));
}

TEST_F(ColmapText, WriteReadRoundTripIsExact) {
  const Reconstruction model = io_testing::MakeTestModel();
  WriteColmapModelText(model, dir_);
  const Reconstruction read = ReadColmapModelText(dir_);
  io_testing::ExpectModelsEqual(model, read);
  EXPECT_EQ(read.Images().InsertionOrder(), model.Images().InsertionOrder());
  // Text -> model -> text reproduces the files.
  WriteColmapModelText(read, dir_ / "again");
  for (const char* name : {"cameras.txt", "images.txt", "points3D.txt"}) {
    EXPECT_EQ(ReadBytes(dir_ / name), ReadBytes(dir_ / "again" / name)) << name;
  }
  EXPECT_NE(ReadBytes(dir_ / "images.txt").find("img_4.jpg\n"), std::string::npos);
}

TEST_F(ColmapText, CameraLineErrors) {
  WriteModel("1 PINHOLE 10 10\n", kImages, kPoints);
  ExpectError({"cameras.txt:1:", "takes 4 parameters", "got 0"});
  WriteModel("# c\n1 FOO 10 10 1 2 3\n", kImages, kPoints);
  ExpectError({"cameras.txt:2:", "unknown camera model 'FOO'"});
  WriteModel("1 PINHOLE 10\n", kImages, kPoints);
  ExpectError({"cameras.txt:1:", "got 3 tokens"});
  WriteModel("1 SIMPLE_PINHOLE 10 10 1 2 x3\n", kImages, kPoints);
  ExpectError({"cameras.txt:1:", "'x3' is not a finite number"});
  WriteModel("1 SIMPLE_PINHOLE 10 10 1 nan 3\n", kImages, kPoints);
  ExpectError({"cameras.txt:1:", "'nan'"});
  WriteModel("1 SIMPLE_PINHOLE 10 10 1 inf 3\n", kImages, kPoints);
  ExpectError({"cameras.txt:1:", "'inf'"});
  WriteModel("-1 SIMPLE_PINHOLE 10 10 1 2 3\n", kImages, kPoints);
  ExpectError({"cameras.txt:1:", "camera id '-1'"});
  WriteModel("4294967296 SIMPLE_PINHOLE 10 10 1 2 3\n", kImages, kPoints);
  ExpectError({"cameras.txt:1:", "camera id '4294967296'"});
  WriteModel("1 SIMPLE_PINHOLE 0 10 1 2 3\n2 PINHOLE 1 1 1 1 1 1\n", kImages, kPoints);
  ExpectError({dir_.string() + ": camera 1 has an empty image size"});
  WriteModel("1 SIMPLE_PINHOLE 1 1 1 2 3\n1 SIMPLE_PINHOLE 1 1 1 2 3\n", kImages, kPoints);
  ExpectError({"cameras.txt:2:", "camera 1 appears twice"});
}

TEST_F(ColmapText, ImageLineErrors) {
  WriteModel(kCameras, "5 1 0 0 0 0 0 0 1 a b.png\n\n", "");
  ExpectError({"images.txt:1:", "got 11 tokens"});
  WriteModel(kCameras, "5 1 0 0 0 0 0 0 1 a.png\n1 2\n", "");
  ExpectError({"images.txt:2:", "triples", "got 2 tokens"});
  WriteModel(kCameras, "5 1 0 0 0 0 0 0 1 a.png\n1 2 -2\n", "");
  ExpectError({"images.txt:2:", "point3D id '-2'"});
  WriteModel(kCameras, "5 1 0 0 0 0 0 0 1 a.png\n1 nan -1\n", "");
  ExpectError({"images.txt:2:", "'nan'"});
  WriteModel(kCameras, "# x\n5 1 0 0 0 0 0 0 1 a.png", "");
  ExpectError({"images.txt:2:", "no POINTS2D line"});
  WriteModel(kCameras, "5 1 0 0 0 0 0 0 8 a.png\n\n", "");
  ExpectError({dir_.string() + ": image 5", "camera 8"});
  WriteModel(kCameras, "5 0 0 0 0 0 0 0 1 a.png\n\n", "");
  ExpectError({dir_.string() + ": image 5", "zero pose"});
  WriteModel(kCameras, "5 1 0 0 0 0 0 0 1 a.png\n\n5 1 0 0 0 0 0 0 1 b.png\n\n", "");
  ExpectError({"images.txt:3:", "image 5 appears twice"});
}

TEST_F(ColmapText, PointLineErrors) {
  WriteModel(kCameras, kImages, "3 0.25 -0.5 4 10 20 30 0.75 5\n");
  ExpectError({"points3D.txt:1:", "got 9 tokens"});
  WriteModel(kCameras, kImages, "3 0.25 -0.5 4 10 256 30 0.75 5 0 9 1\n");
  ExpectError({"points3D.txt:1:", "colour '256'"});
  WriteModel(kCameras, kImages, "#\n#\n3 0.25 -0.5 4 10 20 30 0.75 5 0 9 1 8 1\n");
  ExpectError({dir_.string() + ": point 3 has an observation in image 8"});
  WriteModel(kCameras, kImages, "3 0.25 -0.5 4 10 20 30 0.75 5 0\n");
  ExpectError({dir_.string() + ": image 9 observation 1 links to point 3"});
  WriteModel(kCameras, kImages, "");
  ExpectError({dir_.string() + ": image 5", "point 3, which is not in the model"});
  WriteModel(kCameras, kImages, "3 0.25 -0.5 4 10 20 30 inf 5 0 9 1\n");
  ExpectError({"points3D.txt:1:", "error 'inf'"});
}

TEST_F(ColmapText, WriterRejectsNamesItCouldNotReadBack) {
  Reconstruction model = io_testing::MakeTestModel();
  model.GetImage(1).name = "with space.jpg";
  ExpectErrorContains([&] { WriteColmapModelText(model, dir_ / "out"); },
                      {"images.txt", "image 1", "whitespace"});
  EXPECT_FALSE(std::filesystem::exists(dir_ / "out"));
}

TEST_F(ColmapText, ReadColmapModelPicksBinaryThenText) {
  Reconstruction small;
  small.AddCamera(Camera::Create(1, CameraModelId::kPinhole, 100, 64, 48));
  WriteColmapModelText(small, dir_);
  EXPECT_TRUE(IsColmapModelDir(dir_));
  EXPECT_EQ(ReadColmapModel(dir_).Cameras().size(), 1u);
  WriteColmapModel(io_testing::MakeTestModel(), dir_, ModelFormat::kBinary);
  EXPECT_EQ(ReadColmapModel(dir_).Cameras().size(), 3u);
  std::filesystem::remove(dir_ / "images.bin");
  EXPECT_TRUE(IsColmapModelDir(dir_));  // Still a complete text model.
  ExpectErrorContains([&] { ReadColmapModel(dir_); }, {"images.bin", "does not exist"});
  ExpectErrorContains([&] { ReadColmapModel(dir_ / "nope"); }, {"nope", "does not exist"});
  std::filesystem::create_directories(dir_ / "empty");
  EXPECT_FALSE(IsColmapModelDir(dir_ / "empty"));
  ExpectErrorContains([&] { ReadColmapModel(dir_ / "empty"); }, {"empty", "no COLMAP model"});
  // CheckColmapModelDir says what is missing.
  EXPECT_NO_THROW(CheckColmapModelDir(dir_));
  ExpectErrorContains([&] { CheckColmapModelDir(dir_ / "empty"); },
                      {"empty: not a COLMAP model (no cameras/images/points3D"});
  ExpectErrorContains([&] { CheckColmapModelDir(dir_ / "nope"); },
                      {"nope: not a COLMAP model (the folder does not exist)"});
  std::filesystem::create_directories(dir_ / "partial");
  std::filesystem::copy_file(dir_ / "cameras.txt", dir_ / "partial" / "cameras.txt");
  ExpectErrorContains(
      [&] { CheckColmapModelDir(dir_ / "partial"); },
      {"incomplete COLMAP model: has cameras.txt but not images.txt, points3D.txt"});
}

TEST(ColmapTextShared, GroundTruthModelsRoundTrip) {
  const auto shared = testing::SharedDataDir();
  if (!shared) GTEST_SKIP() << "no shared data directory";
  const auto scratch = testing::MakeScratchDir();
  int count = 0;
  for (const auto& entry : std::filesystem::directory_iterator(*shared)) {
    const auto model_dir = entry.path() / "gt-colmap";
    if (!IsColmapModelDir(model_dir)) continue;
    SCOPED_TRACE(model_dir.string());
    const Reconstruction gt = ReadColmapModel(model_dir);
    EXPECT_GT(gt.Images().size(), 0u);
    const auto dir = scratch / entry.path().filename();
    WriteColmapModelText(gt, dir / "txt");
    io_testing::ExpectModelsEqual(gt, ReadColmapModelText(dir / "txt"));
    WriteColmapModelBinary(gt, dir / "bin");
    const Reconstruction from_bin = ReadColmapModelBinary(dir / "bin");
    io_testing::ExpectModelsEqual(gt, from_bin);
    EXPECT_EQ(from_bin.Images().InsertionOrder(), gt.Images().InsertionOrder());
    ++count;
  }
  if (count == 0) GTEST_SKIP() << "no gt-colmap models in " << shared->string();
}

}  // namespace
}  // namespace densesfm
