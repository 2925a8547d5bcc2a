#include <cstring>
#include <limits>
#include <random>

#include <gtest/gtest.h>

#include "densesfm/io/colmap_model.h"
#include "densesfm/io/io_test_util.h"
#include "densesfm/testing/testing.h"

namespace densesfm {
namespace {

using io_testing::ExpectErrorContains;
using io_testing::ReadBytes;
using io_testing::WriteBytes;

template <typename T>
void Poke(std::string* bytes, size_t offset, T value) {
  std::memcpy(bytes->data() + offset, &value, sizeof(T));
}

TEST(ColmapBinary, RoundTripIsExactAndByteIdentical) {
  const auto dir = testing::MakeScratchDir();
  const Reconstruction model = io_testing::MakeTestModel();
  WriteColmapModelBinary(model, dir / "a");
  const Reconstruction read = ReadColmapModelBinary(dir / "a");
  io_testing::ExpectModelsEqual(model, read);
  EXPECT_EQ(read.Images().InsertionOrder(), (std::vector<image_t>{4, 1, 3, 2}));
  EXPECT_EQ(read.Cameras().InsertionOrder(), (std::vector<camera_t>{7, 2, 3}));
  WriteColmapModelBinary(read, dir / "b");
  for (const char* name : {"cameras.bin", "images.bin", "points3D.bin"}) {
    EXPECT_EQ(ReadBytes(dir / "a" / name), ReadBytes(dir / "b" / name)) << name;
  }
  // Exact sizes from the layout: 8 + per camera 24 + 8 * params.
  EXPECT_EQ(ReadBytes(dir / "a" / "cameras.bin").size(), 8u + 3 * 24 + 8 * (4 + 4 + 8));
}

TEST(ColmapBinary, KeepsUnnormalisedQuaternionsAndNegativeZeroBitExact) {
  const auto dir = testing::MakeScratchDir();
  Reconstruction model = io_testing::MakeTestModel();
  model.GetImage(1).cam_from_world.rotation = Eigen::Quaterniond(2.0, -0.0, 0.1, 1e-17);
  WriteColmapModelBinary(model, dir);
  const Reconstruction read = ReadColmapModelBinary(dir);
  const Eigen::Quaterniond& q = read.GetImage(1).cam_from_world.rotation;
  EXPECT_EQ(q.w(), 2.0);
  EXPECT_TRUE(std::signbit(q.x()));
  EXPECT_EQ(q.z(), 1e-17);
}

TEST(ColmapBinary, EmptyModel) {
  const auto dir = testing::MakeScratchDir();
  WriteColmapModelBinary(Reconstruction(), dir);
  EXPECT_EQ(ReadBytes(dir / "points3D.bin"), std::string(8, '\0'));
  EXPECT_EQ(ReadColmapModelBinary(dir).Images().size(), 0u);
}

class ColmapBinaryErrors : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::MakeScratchDir();
    WriteColmapModelBinary(io_testing::MakeTestModel(), dir_);
  }
  void Expect(const std::vector<std::string>& parts) {
    ExpectErrorContains([&] { ReadColmapModelBinary(dir_); }, parts);
  }
  std::filesystem::path dir_;
};

TEST_F(ColmapBinaryErrors, TruncatedFiles) {
  for (const char* name : {"cameras.bin", "images.bin", "points3D.bin"}) {
    SetUp();
    std::string bytes = ReadBytes(dir_ / name);
    WriteBytes(dir_ / name, bytes.substr(0, bytes.size() - 5));
    Expect({name, "truncated"});
    WriteBytes(dir_ / name, bytes.substr(0, 3));
    Expect({name, "truncated"});
  }
}

TEST_F(ColmapBinaryErrors, CountsLargerThanTheFile) {
  std::string bytes = ReadBytes(dir_ / "images.bin");
  Poke<uint64_t>(&bytes, 0, uint64_t{1} << 60);
  WriteBytes(dir_ / "images.bin", bytes);
  Expect({"images.bin", "number of images", "cannot fit"});

  SetUp();
  bytes = ReadBytes(dir_ / "images.bin");
  // First image: id(4) + pose(56) + camera(4) + "img_4.jpg\0"(10), then num_points2D.
  Poke<uint64_t>(&bytes, 8 + 4 + 56 + 4 + 10, std::numeric_limits<uint64_t>::max() / 2);
  WriteBytes(dir_ / "images.bin", bytes);
  Expect({"images.bin", "number of points2D", "cannot fit"});

  SetUp();
  bytes = ReadBytes(dir_ / "points3D.bin");
  Poke<uint64_t>(&bytes, 8 + 8 + 24 + 3 + 8, uint64_t{1} << 40);  // First track length.
  WriteBytes(dir_ / "points3D.bin", bytes);
  Expect({"points3D.bin", "track length", "cannot fit"});
}

TEST_F(ColmapBinaryErrors, UnknownCameraModelId) {
  std::string bytes = ReadBytes(dir_ / "cameras.bin");
  Poke<int32_t>(&bytes, 8 + 4, 99);
  WriteBytes(dir_ / "cameras.bin", bytes);
  Expect({"cameras.bin", "camera 7", "unknown camera model id 99"});
}

TEST_F(ColmapBinaryErrors, NonFiniteValues) {
  std::string bytes = ReadBytes(dir_ / "cameras.bin");
  Poke<double>(&bytes, 8 + 24, std::numeric_limits<double>::quiet_NaN());
  WriteBytes(dir_ / "cameras.bin", bytes);
  Expect({dir_.string() + ": camera 7", "non-finite"});

  SetUp();
  bytes = ReadBytes(dir_ / "points3D.bin");
  Poke<double>(&bytes, 8 + 8, std::numeric_limits<double>::infinity());
  WriteBytes(dir_ / "points3D.bin", bytes);
  Expect({dir_.string() + ": point 1", "non-finite"});
}

TEST_F(ColmapBinaryErrors, IdsThatDoNotResolve) {
  std::string bytes = ReadBytes(dir_ / "images.bin");
  Poke<uint32_t>(&bytes, 8 + 4 + 56, 42);  // First image's camera id.
  WriteBytes(dir_ / "images.bin", bytes);
  Expect({dir_.string() + ": image 4", "camera 42"});

  SetUp();
  bytes = ReadBytes(dir_ / "points3D.bin");
  Poke<uint32_t>(&bytes, 8 + 8 + 24 + 3 + 8 + 8, 77);  // First track element's image.
  WriteBytes(dir_ / "points3D.bin", bytes);
  Expect({dir_.string() + ": image 4 observation 0 links to point 1, whose track lacks it"});

  SetUp();
  bytes = ReadBytes(dir_ / "points3D.bin");
  Poke<uint64_t>(&bytes, 8, 1000);  // Point 1 renamed: image links point nowhere.
  WriteBytes(dir_ / "points3D.bin", bytes);
  Expect({dir_.string() + ":", "point 1, which is not in the model"});
}

TEST_F(ColmapBinaryErrors, TrailingBytesDuplicatesAndMissingFiles) {
  WriteBytes(dir_ / "cameras.bin", ReadBytes(dir_ / "cameras.bin") + "x");
  Expect({"cameras.bin", "trailing"});

  SetUp();
  std::string bytes = ReadBytes(dir_ / "cameras.bin");
  Poke<uint32_t>(&bytes, 8 + 24 + 32, 7);  // Second camera (PINHOLE) takes id 7 too.
  WriteBytes(dir_ / "cameras.bin", bytes);
  Expect({"cameras.bin", "camera 7 appears twice"});

  SetUp();
  std::filesystem::remove(dir_ / "points3D.bin");
  Expect({"points3D.bin", "does not exist"});
}

// Any corruption must end in success or a densesfm::Error, never another
// exception, a crash or a runaway allocation (run under ASan to see those).
TEST(ColmapBinary, CorruptFilesNeverCrash) {
  const auto dir = testing::MakeScratchDir();
  WriteColmapModelBinary(io_testing::MakeTestModel(), dir / "good");
  std::mt19937 rng(7);
  int errors = 0;
  const auto try_read = [&] {
    try {
      ReadColmapModelBinary(dir);
    } catch (const Error&) {
      ++errors;
    }
  };
  for (const char* name : {"cameras.bin", "images.bin", "points3D.bin"}) {
    SCOPED_TRACE(name);
    for (const char* other : {"cameras.bin", "images.bin", "points3D.bin"}) {
      std::filesystem::copy_file(dir / "good" / other, dir / other,
                                 std::filesystem::copy_options::overwrite_existing);
    }
    const std::string good = ReadBytes(dir / "good" / name);
    for (size_t size = 0; size < good.size(); ++size) {
      WriteBytes(dir / name, good.substr(0, size));
      try_read();
    }
    for (int trial = 0; trial < 150; ++trial) {
      std::string bad = good;
      for (int k = 0; k < 3; ++k) bad[rng() % bad.size()] = static_cast<char>(rng());
      WriteBytes(dir / name, bad);
      try_read();
    }
  }
  EXPECT_GT(errors, 500);
}

TEST(ColmapBinary, WriterRejectsBadModelWithoutLeavingFiles) {
  const auto dir = testing::MakeScratchDir() / "out";
  Reconstruction model = io_testing::MakeTestModel();
  model.GetCamera(3).params.pop_back();
  ExpectErrorContains([&] { WriteColmapModelBinary(model, dir); },
                      {"cameras.bin", "camera 3", "7 parameters"});
  EXPECT_FALSE(std::filesystem::exists(dir));
}

}  // namespace
}  // namespace densesfm
