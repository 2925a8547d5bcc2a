#include <gtest/gtest.h>

#include <cmath>

#include "densesfm/io/io_test_util.h"
#include "densesfm/io/ply.h"
#include "densesfm/testing/testing.h"

namespace densesfm {
namespace {

using io_testing::ExpectErrorContains;
using io_testing::ReadBytes;
using io_testing::WriteBytes;

PointCloud MakeCloud(bool colors, bool normals) {
  PointCloud cloud;
  for (int i = 0; i < 5; ++i) {
    cloud.points.emplace_back(0.5 * i, -1.25 + i, 3.0 / (i + 1));
    if (colors) cloud.colors.emplace_back(i, 255 - i, 7 * i);
    if (normals) cloud.normals.emplace_back(0, i % 2, 1 - i % 2);
  }
  return cloud;
}

void ExpectCloudsEqual(const PointCloud& a, const PointCloud& b, bool as_float) {
  ASSERT_EQ(a.points.size(), b.points.size());
  for (size_t i = 0; i < a.points.size(); ++i) {
    if (as_float) {
      EXPECT_EQ(a.points[i].cast<float>(), b.points[i].cast<float>()) << i;
    } else {
      EXPECT_EQ(a.points[i], b.points[i]) << i;
    }
  }
  EXPECT_EQ(a.colors, b.colors);
  EXPECT_EQ(a.normals, b.normals);
}

TEST(Ply, RoundTripsAllFormatCombinations) {
  const auto dir = testing::MakeScratchDir();
  for (const PlyFormat format : {PlyFormat::kBinaryLittleEndian, PlyFormat::kAscii}) {
    for (const bool double_precision : {false, true}) {
      for (const bool extras : {false, true}) {
        SCOPED_TRACE(::testing::Message() << int(format) << double_precision << extras);
        const PointCloud cloud = MakeCloud(extras, extras);
        WritePly(dir / "c.ply", cloud, format, double_precision);
        ExpectCloudsEqual(cloud, ReadPly(dir / "c.ply"), !double_precision);
      }
    }
  }
  // Binary float32: header + 5 * (3 floats + 3 floats + 3 bytes).
  WritePly(dir / "c.ply", MakeCloud(true, true));
  const std::string bytes = ReadBytes(dir / "c.ply");
  EXPECT_EQ(bytes.size() - bytes.find("end_header\n") - 11, 5u * (12 + 12 + 3));
}

TEST(Ply, ReadsForeignLayoutsAndSkipsOtherData) {
  const auto dir = testing::MakeScratchDir();
  // Extra element before the vertices, mixed types, a list in the vertex
  // element, diffuse_* colours, faces afterwards.
  std::string header =
      "ply\r\nformat binary_little_endian 1.0\ncomment hi\nobj_info x\n"
      "element camera 1\nproperty short a\nproperty list uchar int ids\n"
      "element vertex 2\nproperty double x\nproperty ushort junk\nproperty float y\n"
      "property float z\nproperty list uint8 float32 extra\nproperty uchar diffuse_red\n"
      "property uchar diffuse_green\nproperty uchar diffuse_blue\nproperty char flag\n"
      "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
  io_testing::WriteBytes(dir / "a.ply", "");
  std::string body;
  const auto put = [&body](const auto value) {
    body.append(reinterpret_cast<const char*>(&value), sizeof(value));
  };
  put(int16_t{5});
  put(uint8_t{2});
  put(int32_t{1});
  put(int32_t{2});
  for (int i = 0; i < 2; ++i) {
    put(1.5 + i);
    put(uint16_t{9});
    put(2.5f + i);
    put(-3.5f);
    put(uint8_t{1});
    put(0.0f);
    put(uint8_t(10 + i));
    put(uint8_t{20});
    put(uint8_t{30});
    put(int8_t{-1});
  }
  put(uint8_t{3});  // Face: not parsed, and need not be complete.
  WriteBytes(dir / "a.ply", header + body);
  const PointCloud cloud = ReadPly(dir / "a.ply");
  ASSERT_EQ(cloud.points.size(), 2u);
  EXPECT_EQ(cloud.points[1], Eigen::Vector3d(2.5, 3.5, -3.5));
  EXPECT_EQ(cloud.colors, (std::vector<Vector3ub>{{10, 20, 30}, {11, 20, 30}}));
  EXPECT_TRUE(cloud.normals.empty());

  WriteBytes(dir / "b.ply",
             "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
             "property int z\nproperty float nx\nproperty float ny\nproperty float nz\n"
             "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
             "1 2 3 0 0 1\n\n4 5 6 1 0 0\n3 0 1 2\n");
  const PointCloud ascii = ReadPly(dir / "b.ply");
  ASSERT_EQ(ascii.points.size(), 2u);
  EXPECT_EQ(ascii.points[1], Eigen::Vector3d(4, 5, 6));
  EXPECT_EQ(ascii.normals[0], Eigen::Vector3d(0, 0, 1));
  EXPECT_TRUE(ascii.colors.empty());
}

TEST(Ply, Errors) {
  const auto dir = testing::MakeScratchDir();
  const auto path = dir / "bad.ply";
  const auto expect = [&](const std::string& contents, const std::vector<std::string>& parts) {
    WriteBytes(path, contents);
    ExpectErrorContains([&] { ReadPly(path); }, parts);
  };
  const std::string xyz =
      "element vertex 2\nproperty float x\nproperty float y\nproperty float z\n";
  expect("plyx\n", {"bad.ply:1:", "does not start with 'ply'"});
  expect("ply\nformat ascii 1.0\n" + xyz, {"bad.ply", "no end_header"});
  expect("ply\nformat binary_big_endian 1.0\n" + xyz + "end_header\n", {"bad.ply:2:", "big"});
  expect("ply\n" + xyz + "end_header\n", {"bad.ply", "no format line"});
  expect(
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
      "end_header\n1 2\n3 4\n",
      {"bad.ply", "no scalar property 'z'"});
  expect("ply\nformat ascii 1.0\nproperty float x\nend_header\n", {"bad.ply:3:", "before any"});
  expect("ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n",
         {"bad.ply:4:", "unknown property type 'quad'"});
  expect("ply\nformat ascii 1.0\nelement face 1\nend_header\n", {"bad.ply", "no vertex element"});
  expect("ply\nformat ascii 1.0\n" + xyz + "end_header\n1 2 3\n",
         {"bad.ply", "truncated", "1 of 2"});
  expect("ply\nformat ascii 1.0\n" + xyz + "end_header\n1 2 3\n1 2\n", {"bad.ply:9:", "too few"});
  expect("ply\nformat ascii 1.0\n" + xyz + "end_header\n1 2 3\n1 2 x\n", {"bad.ply:9:", "'x'"});
  expect("ply\nformat ascii 1.0\n" + xyz + "end_header\n1 2 3\n1 2 3 4\n",
         {"bad.ply:9:", "4 values"});
  expect("ply\nformat binary_little_endian 1.0\n" + xyz + "end_header\n" + std::string(23, '\0'),
         {"bad.ply", "vertex count 2 is too large"});
  expect(
      "ply\nformat binary_little_endian 1.0\nelement vertex 99999999999999\nproperty float x\n"
      "property float y\nproperty float z\nend_header\n" +
          std::string(24, '\0'),
      {"bad.ply", "vertex count 99999999999999 is too large"});
  expect(
      "ply\nformat ascii 1.0\nelement vertex 99999999999999\nproperty float x\n"
      "property float y\nproperty float z\nend_header\n1 2 3\n",
      {"bad.ply", "too large"});
  // A list in an earlier element whose length runs past the end of the file.
  expect("ply\nformat binary_little_endian 1.0\nelement a 1\nproperty list uchar double v\n" + xyz +
             "end_header\n\xff" + std::string(30, '\0'),
         {"bad.ply", "truncated"});
  expect("", {"bad.ply", "no end_header"});
  ExpectErrorContains([&] { ReadPly(dir / "missing.ply"); }, {"missing.ply", "does not exist"});
}

TEST(Ply, EveryTruncationIsAnError) {
  const auto dir = testing::MakeScratchDir();
  for (const PlyFormat format : {PlyFormat::kBinaryLittleEndian, PlyFormat::kAscii}) {
    WritePly(dir / "good.ply", MakeCloud(true, true), format);
    const std::string good = ReadBytes(dir / "good.ply");
    // The ASCII file may lose its final newline and still be complete.
    const size_t complete = format == PlyFormat::kAscii ? good.size() - 1 : good.size();
    for (size_t size = 0; size < complete; ++size) {
      WriteBytes(dir / "t.ply", good.substr(0, size));
      bool handled = false;
      try {
        const PointCloud cloud = ReadPly(dir / "t.ply");
        // Cutting inside the last ASCII number can leave a shorter valid number.
        handled = format == PlyFormat::kAscii && cloud.points.size() == 5;
      } catch (const Error&) {
        handled = true;
      }
      EXPECT_TRUE(handled) << "size " << size;
    }
  }
}

TEST(Ply, WriterChecksSizesAndFromReconstructionKeepsColours) {
  const auto dir = testing::MakeScratchDir();
  PointCloud cloud = MakeCloud(true, false);
  cloud.colors.pop_back();
  ExpectErrorContains([&] { WritePly(dir / "x.ply", cloud); }, {"x.ply", "4 colours for 5"});
  EXPECT_FALSE(std::filesystem::exists(dir / "x.ply"));

  const Reconstruction model = io_testing::MakeTestModel();
  const PointCloud from_model = PointCloudFromReconstruction(model);
  ASSERT_EQ(from_model.points.size(), 4u);
  EXPECT_EQ(from_model.points[0], model.GetPoint3D(1).xyz);
  EXPECT_EQ(from_model.colors[0], Vector3ub(255, 0, 12));
  EXPECT_EQ(from_model.colors[2], Vector3ub(128, 64, 32));
  WritePly(dir / "m.ply", from_model, PlyFormat::kAscii, true);
  ExpectCloudsEqual(from_model, ReadPly(dir / "m.ply"), false);
}

TEST(Ply, ReadsMeshesAndFanTriangulatesPolygons) {
  const auto dir = testing::MakeScratchDir();
  const std::string vertices =
      "element vertex 4\nproperty float x\nproperty float y\nproperty float z\n";
  WriteBytes(dir / "quad.ply", "ply\nformat ascii 1.0\n" + vertices +
                                   "element face 2\nproperty uchar flags\n"
                                   "property list uchar int vertex_index\nend_header\n"
                                   "0 0 0\n1 0 0\n1 1 0\n0 1 0\n7 4 0 1 2 3\n7 3 0 1 3\n");
  const TriangleMesh quad = ReadPlyMesh(dir / "quad.ply");
  ASSERT_EQ(quad.vertices.size(), 4u);
  EXPECT_EQ(quad.triangles, (std::vector<Eigen::Vector3i>{{0, 1, 2}, {0, 2, 3}, {0, 1, 3}}));

  std::string body;
  const auto put = [&body](const auto value) {
    body.append(reinterpret_cast<const char*>(&value), sizeof(value));
  };
  for (const float v : {0.f, 0.f, 0.f, 2.f, 0.f, 0.f, 0.f, 2.f, 0.f, 0.f, 0.f, 2.f}) put(v);
  put(uint8_t{3});
  for (const int32_t i : {0, 1, 2}) put(i);
  put(uint8_t{3});
  for (const int32_t i : {0, 2, 3}) put(i);
  const std::string binary_header = "ply\nformat binary_little_endian 1.0\n" + vertices +
                                    "element face 2\nproperty list uchar int vertex_indices\n"
                                    "end_header\n";
  WriteBytes(dir / "tet.ply", binary_header + body);
  const TriangleMesh tet = ReadPlyMesh(dir / "tet.ply");
  EXPECT_EQ(tet.vertices[3], Eigen::Vector3d(0, 0, 2));
  EXPECT_EQ(tet.triangles, (std::vector<Eigen::Vector3i>{{0, 1, 2}, {0, 2, 3}}));
  // A point cloud read of the same file ignores the faces.
  EXPECT_EQ(ReadPly(dir / "tet.ply").points.size(), 4u);

  body.replace(body.size() - 4, 4, std::string("\x09\0\0\0", 4));
  WriteBytes(dir / "bad-index.ply", binary_header + body);
  ExpectErrorContains([&] { ReadPlyMesh(dir / "bad-index.ply"); },
                      {"bad-index.ply", "refers to vertex 9 of 4"});
  // Indices stored as floats must still be valid indices.
  std::string float_body = body.substr(0, 12 * 4);
  float_body += '\x03';
  for (const float i : {0.f, 1.f, std::nanf("")}) {
    float_body.append(reinterpret_cast<const char*>(&i), sizeof(i));
  }
  WriteBytes(dir / "float-index.ply",
             "ply\nformat binary_little_endian 1.0\n" + vertices +
                 "element face 1\nproperty list uchar float vertex_indices\nend_header\n" +
                 float_body);
  ExpectErrorContains([&] { ReadPlyMesh(dir / "float-index.ply"); },
                      {"float-index.ply", "not a valid index"});
  WriteBytes(dir / "points.ply",
             "ply\nformat ascii 1.0\n" + vertices + "end_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n");
  ExpectErrorContains([&] { ReadPlyMesh(dir / "points.ply"); }, {"points.ply", "no faces"});
  WriteBytes(dir / "line.ply", "ply\nformat ascii 1.0\n" + vertices +
                                   "element face 1\nproperty list uchar int vertex_indices\n"
                                   "end_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 1\n");
  ExpectErrorContains([&] { ReadPlyMesh(dir / "line.ply"); }, {"line.ply", "2 vertices"});
}

}  // namespace
}  // namespace densesfm
