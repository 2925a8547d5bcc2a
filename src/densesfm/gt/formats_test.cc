// Every importer on small inputs written by the tests, with exact ground
// truth, and the bad-input errors.

#include <cmath>
#include <cstring>
#include <functional>

#include <gtest/gtest.h>
#include <zlib.h>

#include "densesfm/gt/gt_import.h"
#include "densesfm/gt/image_size.h"
#include "densesfm/gt/npz.h"
#include "densesfm/gt/projection.h"
#include "densesfm/gt/test_util.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

using gt_test::PutLE;
using gt_test::WritePngHeader;
using gt_test::WriteText;

void ExpectError(const std::function<void()>& f, const std::string& substring) {
  try {
    f();
    ADD_FAILURE() << "no Error thrown; expected one containing '" << substring << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(substring), std::string::npos)
        << "message: " << e.what() << "\nexpected to contain: " << substring;
  }
}

// A fixed scene: camera i sits on a circle and looks at the origin.
struct TrueView {
  Eigen::Matrix3d K;
  Eigen::Matrix3d R;  // cam_from_world
  Eigen::Vector3d t;
  Eigen::Vector3d Center() const { return -R.transpose() * t; }
  Matrix3x4d P() const {
    Matrix3x4d Rt;
    Rt << R, t;
    return K * Rt;
  }
};

TrueView MakeView(int i, double fx = 800.0) {
  TrueView v;
  v.K << fx, 0.0, 321.5, 0.0, fx * 1.01, 239.25, 0.0, 0.0, 1.0;
  const double a = 0.7 * i;
  const Eigen::Vector3d center(4.0 * std::cos(a), 4.0 * std::sin(a), 0.3 * i);
  // Axes: z towards the origin, x horizontal.
  const Eigen::Vector3d z = -center.normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d world_from_cam;
  world_from_cam << x, y, z;
  v.R = world_from_cam.transpose();
  v.t = -v.R * center;
  return v;
}

void ExpectPose(const Image& image, const TrueView& want, double tol = 1e-9) {
  EXPECT_LT((image.cam_from_world.rotation.toRotationMatrix() - want.R).cwiseAbs().maxCoeff(), tol)
      << image.name;
  EXPECT_LT((image.cam_from_world.translation - want.t).cwiseAbs().maxCoeff(), tol) << image.name;
}

std::string Row(const Eigen::RowVectorXd& row) {
  std::string s;
  for (Eigen::Index i = 0; i < row.size(); ++i) s += fmt::format("{:.17g} ", row[i]);
  return s + "\n";
}

// ---------------------------------------------------------------- projection

TEST(GtProjection, RecoversKRtFromScaledNegatedP) {
  const TrueView v = MakeView(3);
  Eigen::Matrix3d K;
  Rigid3d pose;
  DecomposeProjectionMatrix(-3.7 * v.P(), "P", &K, &pose);
  EXPECT_LT((K - v.K).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_NEAR(pose.rotation.toRotationMatrix().determinant(), 1.0, 1e-12);
  EXPECT_LT((pose.rotation.toRotationMatrix() - v.R).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((pose.translation - v.t).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(GtProjection, RejectsSingularAndNonFinite) {
  Matrix3x4d P = MakeView(1).P();
  P.row(2) = P.row(0) + P.row(1);
  Eigen::Matrix3d K;
  Rigid3d pose;
  ExpectError([&] { DecomposeProjectionMatrix(P, "cam.P", &K, &pose); }, "cam.P: singular");
  P = MakeView(1).P();
  P(1, 1) = std::nan("");
  ExpectError([&] { DecomposeProjectionMatrix(P, "cam.P", &K, &pose); }, "non-finite");
}

TEST(GtProjection, NearestRotationChecksOrthonormality) {
  Eigen::Matrix3d M = MakeView(2).R;
  M(0, 0) += 1e-7;
  EXPECT_LT((NearestRotation(M, 1e-3, "r") - MakeView(2).R).norm(), 1e-6);
  ExpectError([&] { NearestRotation(2.0 * M, 1e-3, "r.txt"); }, "r.txt: rotation matrix is not");
  ExpectError([&] { NearestRotation(-MakeView(2).R, 1e-3, "r.txt"); }, "det < 0");
}

// ---------------------------------------------------------------- npz

std::string NpyBytes(const std::vector<double>& values, const std::string& shape, bool f32) {
  std::string header = fmt::format("{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}",
                                   f32 ? "<f4" : "<f8", shape);
  // numpy pads the header with spaces to a multiple of 64 bytes, ending in '\n'.
  while ((10 + header.size() + 1) % 64 != 0) header += ' ';
  header += '\n';
  std::string bytes = std::string("\x93NUMPY\x01\x00", 8);
  bytes += static_cast<char>(header.size() & 0xFF);
  bytes += static_cast<char>(header.size() >> 8);
  bytes += header;
  for (double v : values) {
    if (f32) {
      const float f = static_cast<float>(v);
      bytes.append(reinterpret_cast<const char*>(&f), 4);
    } else {
      bytes.append(reinterpret_cast<const char*>(&v), 8);
    }
  }
  return bytes;
}

// A zip archive with stored (or raw-deflate) entries, as numpy.savez writes.
std::string ZipBytes(const std::vector<std::pair<std::string, std::string>>& entries,
                     bool use_deflate) {
  std::string out, central;
  for (const auto& [name, data] : entries) {
    const uint32_t crc = static_cast<uint32_t>(
        crc32(0L, reinterpret_cast<const Bytef*>(data.data()), static_cast<uInt>(data.size())));
    std::string payload = data;
    if (use_deflate) {
      z_stream s{};
      deflateInit2(&s, 9, Z_DEFLATED, -MAX_WBITS, 8, Z_DEFAULT_STRATEGY);
      payload.assign(deflateBound(&s, static_cast<uLong>(data.size())), '\0');
      s.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data()));
      s.avail_in = static_cast<uInt>(data.size());
      s.next_out = reinterpret_cast<Bytef*>(payload.data());
      s.avail_out = static_cast<uInt>(payload.size());
      deflate(&s, Z_FINISH);
      payload.resize(s.total_out);
      deflateEnd(&s);
    }
    const uint64_t offset = out.size();
    const int method = use_deflate ? 8 : 0;
    PutLE(&out, 0x04034b50, 4);
    PutLE(&out, 20, 2);
    PutLE(&out, 0, 2);
    PutLE(&out, method, 2);
    PutLE(&out, 0, 4);  // Time and date.
    PutLE(&out, crc, 4);
    PutLE(&out, payload.size(), 4);
    PutLE(&out, data.size(), 4);
    PutLE(&out, name.size(), 2);
    PutLE(&out, 0, 2);
    out += name + payload;
    PutLE(&central, 0x02014b50, 4);
    PutLE(&central, 20, 2);
    PutLE(&central, 20, 2);
    PutLE(&central, 0, 2);
    PutLE(&central, method, 2);
    PutLE(&central, 0, 4);
    PutLE(&central, crc, 4);
    PutLE(&central, payload.size(), 4);
    PutLE(&central, data.size(), 4);
    PutLE(&central, name.size(), 2);
    PutLE(&central, 0, 2);
    PutLE(&central, 0, 2);
    PutLE(&central, 0, 2);
    PutLE(&central, 0, 2);
    PutLE(&central, 0, 4);
    PutLE(&central, offset, 4);
    central += name;
  }
  const uint64_t cd_offset = out.size();
  out += central;
  PutLE(&out, 0x06054b50, 4);
  PutLE(&out, 0, 4);
  PutLE(&out, entries.size(), 2);
  PutLE(&out, entries.size(), 2);
  PutLE(&out, central.size(), 4);
  PutLE(&out, cd_offset, 4);
  PutLE(&out, 0, 2);
  return out;
}

TEST(GtNpz, ReadsStoredAndDeflatedFloat64AndFloat32) {
  const auto dir = testing::MakeScratchDir();
  for (bool deflate : {false, true}) {
    const auto path = dir / (deflate ? "d.npz" : "s.npz");
    WriteText(path, ZipBytes({{"a.npy", NpyBytes({1.5, -2.0, 3.25, 1e300, 0, 7}, "(2, 3)", false)},
                              {"b.npy", NpyBytes({0.5, 4.0}, "(2,)", true)}},
                             deflate));
    const auto arrays = ReadNpz(path);
    ASSERT_EQ(arrays.size(), 2u);
    EXPECT_EQ(arrays.at("a").shape, (std::vector<size_t>{2, 3}));
    EXPECT_EQ(arrays.at("a").data, (std::vector<double>{1.5, -2.0, 3.25, 1e300, 0, 7}));
    EXPECT_EQ(arrays.at("b").shape, (std::vector<size_t>{2}));
    EXPECT_EQ(arrays.at("b").data, (std::vector<double>{0.5, 4.0}));
  }
}

TEST(GtNpz, RejectsCorruptArchivesAndUnsupportedArrays) {
  const auto dir = testing::MakeScratchDir();
  WriteText(dir / "text.npz", "this is not a zip archive at all");
  ExpectError([&] { ReadNpz(dir / "text.npz"); }, "text.npz: not a zip archive");
  std::string zip = ZipBytes({{"a.npy", NpyBytes({1, 2, 3}, "(3,)", false)}}, false);
  zip[zip.find("NUMPY") + 80] ^= 0x40;  // Flip a data bit: CRC must catch it.
  WriteText(dir / "crc.npz", zip);
  ExpectError([&] { ReadNpz(dir / "crc.npz"); }, "crc.npz:a.npy: CRC mismatch");
  std::string npy = NpyBytes({1, 2}, "(2,)", false);
  npy.replace(npy.find("<f8"), 3, ">f8");
  ExpectError([&] { ParseNpy(npy, "x.npy"); }, "x.npy: unsupported .npy dtype '>f8'");
  npy = NpyBytes({1, 2}, "(3,)", false);
  ExpectError([&] { ParseNpy(npy, "x.npy"); }, "truncated");
  ExpectError([&] { ReadNpz(dir / "missing.npz"); }, "missing.npz");
}

// ---------------------------------------------------------------- dtu

std::vector<double> Flatten(const Eigen::Matrix4d& m) {
  std::vector<double> v;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) v.push_back(m(r, c));
  }
  return v;
}

TEST(GtDtu, ImportsWorldAndScaleMatrices) {
  const auto dir = testing::MakeScratchDir();
  Eigen::Matrix4d scale_mat = Eigen::Matrix4d::Identity();
  scale_mat.topLeftCorner<3, 3>() *= 2.5;
  scale_mat.topRightCorner<3, 1>() = Eigen::Vector3d(0.5, -1.0, 2.0);
  std::vector<std::pair<std::string, std::string>> entries;
  for (int i = 0; i < 3; ++i) {
    Eigen::Matrix4d world_mat = Eigen::Matrix4d::Identity();
    world_mat.topRows<3>() = 250.0 * MakeView(i).P();  // IDR stores P up to scale.
    entries.emplace_back(fmt::format("world_mat_{}.npy", i),
                         NpyBytes(Flatten(world_mat), "(4, 4)", false));
    entries.emplace_back(fmt::format("scale_mat_{}.npy", i),
                         NpyBytes(Flatten(scale_mat), "(4, 4)", false));
    WritePngHeader(dir / "image" / fmt::format("{:06d}.png", i), 640, 480);
  }
  WriteText(dir / "cameras_sphere.npz", ZipBytes(entries, true));

  const Reconstruction rec = ImportDtu(dir, GtImportOptions());
  ASSERT_EQ(rec.Images().size(), 3u);
  EXPECT_EQ(rec.Cameras().size(), 1u);
  const Camera& camera = rec.Cameras().at(1);
  EXPECT_EQ(camera.width, 640u);
  EXPECT_EQ(camera.height, 480u);
  EXPECT_NEAR(camera.params[0], 800.0, 1e-9);
  EXPECT_NEAR(camera.params[1], 808.0, 1e-9);
  EXPECT_NEAR(camera.params[2], 321.5, 1e-9);
  EXPECT_NEAR(camera.params[3], 239.25, 1e-9);
  for (int i = 0; i < 3; ++i) {
    const Image* image = rec.FindImageWithName(fmt::format("{:06d}.png", i));
    ASSERT_NE(image, nullptr);
    // The normalised frame: x_world = scale_mat * x_norm.
    const Eigen::Vector3d center_norm =
        (MakeView(i).Center() - scale_mat.topRightCorner<3, 1>()) / 2.5;
    EXPECT_LT((image->ProjectionCenter() - center_norm).norm(), 1e-9);
    EXPECT_LT(image->cam_from_world.rotation.angularDistance(Eigen::Quaterniond(MakeView(i).R)),
              1e-9);
  }
  GtImportOptions metric;
  metric.dtu_use_scale_mat = false;
  const Reconstruction rec_metric = ImportDtu(dir / "cameras_sphere.npz", metric);
  for (int i = 0; i < 3; ++i) {
    ExpectPose(*rec_metric.FindImageWithName(fmt::format("{:06d}.png", i)), MakeView(i));
  }
}

TEST(GtDtu, NamesByIndexWithoutImagesAndReportsErrors) {
  const auto dir = testing::MakeScratchDir();
  std::vector<std::pair<std::string, std::string>> entries;
  for (int i : {0, 2, 10}) {  // Numeric, not lexicographic, order.
    Eigen::Matrix4d world_mat = Eigen::Matrix4d::Identity();
    world_mat.topRows<3>() = MakeView(i).P();
    entries.emplace_back(fmt::format("world_mat_{}.npy", i),
                         NpyBytes(Flatten(world_mat), "(4, 4)", true));
  }
  WriteText(dir / "cameras.npz", ZipBytes(entries, false));
  ExpectError([&] { ImportDtu(dir, GtImportOptions()); }, "image size unknown");
  GtImportOptions options;
  options.image_width = 1600;
  options.image_height = 1200;
  const Reconstruction rec = ImportDtu(dir, options);
  ASSERT_EQ(rec.Images().size(), 3u);
  EXPECT_EQ(rec.Images().at(3).name, "000010.png");
  EXPECT_EQ(rec.Cameras().at(1).width, 1600u);
  // float32 matrices: poses to float precision.
  ExpectPose(rec.Images().at(3), MakeView(10), 1e-4);

  Eigen::Matrix4d singular = Eigen::Matrix4d::Zero();
  singular(0, 0) = singular(1, 1) = 1.0;
  WriteText(dir / "bad" / "cameras.npz",
            ZipBytes({{"world_mat_0.npy", NpyBytes(Flatten(singular), "(4, 4)", false)}}, false));
  ExpectError([&] { ImportDtu(dir / "bad", options); }, "world_mat_0: singular projection matrix");
  WriteText(dir / "empty" / "cameras.npz",
            ZipBytes({{"other.npy", NpyBytes({1.0}, "(1,)", false)}}, false));
  ExpectError([&] { ImportDtu(dir / "empty", options); }, "no world_mat_<i> arrays");
  ExpectError([&] { ImportDtu(dir / "nothing", options); }, "no such file or directory");
}

// cameras.npz holding world_mat_i = P of MakeView(i) for i < num_views.
void WriteDtuCameras(const std::filesystem::path& file, int num_views) {
  std::vector<std::pair<std::string, std::string>> entries;
  for (int i = 0; i < num_views; ++i) {
    Eigen::Matrix4d world_mat = Eigen::Matrix4d::Identity();
    world_mat.topRows<3>() = MakeView(i).P();
    entries.emplace_back(fmt::format("world_mat_{}.npy", i),
                         NpyBytes(Flatten(world_mat), "(4, 4)", false));
  }
  WriteText(file, ZipBytes(entries, false));
}

TEST(GtDtu, ImportsTheViewsOfAFolderHoldingASubset) {
  const auto dir = testing::MakeScratchDir();
  WriteDtuCameras(dir / "cameras.npz", 12);
  // Every third view; 000009 sorts before 000010 but is camera 9, not the fourth.
  for (int i : {0, 3, 6, 9, 10}) {
    WritePngHeader(dir / "images" / fmt::format("{:06d}.png", i), 640, 480);
  }
  GtImportOptions options;
  options.dtu_use_scale_mat = false;
  const Reconstruction rec = ImportDtu(dir, options);
  ASSERT_EQ(rec.Images().size(), 5u);
  for (int i : {0, 3, 6, 9, 10}) {
    const Image* image = rec.FindImageWithName(fmt::format("{:06d}.png", i));
    ASSERT_NE(image, nullptr) << i;
    ExpectPose(*image, MakeView(i));
  }

  // A subset must be named by camera numbers.
  WritePngHeader(dir / "images" / "000012.png", 640, 480);
  ExpectError([&] { ImportDtu(dir, options); }, "12 cameras but 6 images in " +
                                                    (dir / "images").string() +
                                                    ", and image '000012.png' names no camera");
  std::filesystem::remove(dir / "images" / "000012.png");
  WritePngHeader(dir / "images" / "left.png", 640, 480);
  ExpectError([&] { ImportDtu(dir, options); }, "image 'left.png' names no camera");
}

TEST(GtDtu, PairsUnnumberedImagesWithTheCamerasInOrder) {
  const auto dir = testing::MakeScratchDir();
  WriteDtuCameras(dir / "cameras.npz", 2);
  WritePngHeader(dir / "image" / "a.png", 640, 480);
  WritePngHeader(dir / "image" / "b.png", 640, 480);
  GtImportOptions options;
  options.dtu_use_scale_mat = false;
  const Reconstruction rec = ImportDtu(dir, options);
  ASSERT_EQ(rec.Images().size(), 2u);
  ExpectPose(*rec.FindImageWithName("a.png"), MakeView(0));
  ExpectPose(*rec.FindImageWithName("b.png"), MakeView(1));
}

// ---------------------------------------------------------------- nerf

TEST(GtNerf, ConvertsOpenGLCameraToWorld) {
  const auto dir = testing::MakeScratchDir();
  WritePngHeader(dir / "train" / "r_0.png", 400, 300);
  WritePngHeader(dir / "train" / "r_1.png", 400, 300);
  // r_0: identity c2w (looks down world -z); r_1: moved to (1, 2, 3).
  WriteText(dir / "transforms_train.json", R"({
    "camera_angle_x": 0.6911112070083618,
    "frames": [
      {"file_path": "./train/r_0", "transform_matrix":
        [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]},
      {"file_path": "./train/r_1", "transform_matrix":
        [[1, 0, 0, 1], [0, 1, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]]}
    ]})");
  const Reconstruction rec = ImportNerf(dir, GtImportOptions());
  ASSERT_EQ(rec.Images().size(), 2u);
  EXPECT_EQ(rec.Cameras().size(), 1u);
  const Image* image = rec.FindImageWithName("train/r_0.png");
  ASSERT_NE(image, nullptr);
  const Camera& camera = rec.CameraOf(*image);
  const double f = 0.5 * 400 / std::tan(0.5 * 0.6911112070083618);
  EXPECT_NEAR(camera.params[0], f, 1e-9);
  EXPECT_NEAR(camera.params[1], f, 1e-9);
  EXPECT_EQ(camera.params[2], 200.0);
  EXPECT_EQ(camera.params[3], 150.0);
  // A point ahead (-z), right (+x) and up (+y) in OpenGL lands right of and
  // above the image centre.
  Eigen::Vector2d xy;
  ASSERT_TRUE(camera.ProjectPoint(image->cam_from_world * Eigen::Vector3d(1, 1, -5), &xy));
  EXPECT_NEAR(xy.x(), 200.0 + 0.2 * f, 1e-9);
  EXPECT_NEAR(xy.y(), 150.0 - 0.2 * f, 1e-9);
  const Image* moved = rec.FindImageWithName("train/r_1.png");
  ASSERT_NE(moved, nullptr);
  EXPECT_LT((moved->ProjectionCenter() - Eigen::Vector3d(1, 2, 3)).norm(), 1e-12);
}

TEST(GtNerf, ExplicitIntrinsicsAndErrors) {
  const auto dir = testing::MakeScratchDir();
  WriteText(dir / "t.json", R"({"fl_x": 500, "fl_y": 510, "cx": 100.5, "cy": 80, "w": 200,
    "h": 160, "frames": [{"file_path": "a.jpg", "transform_matrix":
    [[0, 0, 1, 5], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]]}]})");
  const Reconstruction rec = ImportNerf(dir / "t.json", GtImportOptions());
  const Camera& camera = rec.Cameras().at(1);
  EXPECT_EQ(camera.params, (std::vector<double>{500, 510, 100.5, 80}));
  EXPECT_EQ(camera.width, 200u);
  // Camera at (5,0,0), GL -z axis = -world x: looks at the origin.
  const Image& image = rec.Images().at(1);
  EXPECT_LT((image.ViewingDirection() - Eigen::Vector3d(-1, 0, 0)).norm(), 1e-12);

  WriteText(dir / "bad.json", "{\"frames\": [ {\"file_path\": ");
  ExpectError([&] { ImportNerf(dir / "bad.json", GtImportOptions()); }, "bad.json: invalid JSON");
  WriteText(dir / "overflow.json",
            "{\"w\": 1e999, \"frames\": []}");  // out_of_range, not parse_error
  ExpectError([&] { ImportNerf(dir / "overflow.json", GtImportOptions()); },
              "overflow.json: invalid JSON");
  WriteText(dir / "nofocal.json", R"({"w": 2, "h": 2, "frames": [{"file_path": "a.png",
    "transform_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]})");
  ExpectError([&] { ImportNerf(dir / "nofocal.json", GtImportOptions()); },
              "nofocal.json: frame 0: neither 'fl_x' nor 'camera_angle_x'");
  WriteText(dir / "scaled.json", R"({"fl_x": 5, "w": 2, "h": 2, "frames": [{"file_path": "a.png",
    "transform_matrix": [[2,0,0,0],[0,2,0,0],[0,0,2,0],[0,0,0,1]]}]})");
  ExpectError([&] { ImportNerf(dir / "scaled.json", GtImportOptions()); }, "not orthonormal");
  WriteText(dir / "noimage.json", R"({"fl_x": 5, "frames": [{"file_path": "gone",
    "transform_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]})");
  ExpectError([&] { ImportNerf(dir / "noimage.json", GtImportOptions()); }, "image size unknown");
  WriteText(dir / "huge.json", R"({"fl_x": 5, "w": 1e300, "h": 2, "frames": [{"file_path": "a",
    "transform_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]})");
  ExpectError([&] { ImportNerf(dir / "huge.json", GtImportOptions()); }, "invalid image size");
  ExpectError([&] { ImportNerf(dir / "sub", GtImportOptions()); }, "no such file");
  std::filesystem::create_directories(dir / "emptydir");
  ExpectError([&] { ImportNerf(dir / "emptydir", GtImportOptions()); }, "no transforms.json");
}

// ---------------------------------------------------------------- text formats

std::string StrechaCamera(const TrueView& v, const std::string& distortion = "0 0 0") {
  const Eigen::Matrix3d world_from_cam = v.R.transpose();
  std::string s;
  for (int r = 0; r < 3; ++r) s += Row(v.K.row(r));
  s += distortion + "\n";
  for (int r = 0; r < 3; ++r) s += Row(world_from_cam.row(r));
  s += Row(v.Center().transpose());
  return s + "640 480\n";
}

TEST(GtStrecha, ImportsCameraFiles) {
  const auto dir = testing::MakeScratchDir();
  for (int i = 0; i < 3; ++i) {
    WriteText(dir / "gt_dense_cameras" / fmt::format("{:04d}.jpg.camera", i),
              StrechaCamera(MakeView(i)));
  }
  const Reconstruction rec = ImportStrecha(dir, GtImportOptions());
  ASSERT_EQ(rec.Images().size(), 3u);
  EXPECT_EQ(rec.Cameras().size(), 1u);
  EXPECT_EQ(rec.Cameras().at(1).params, (std::vector<double>{800, 808, 321.5, 239.25}));
  for (int i = 0; i < 3; ++i) {
    const Image* image = rec.FindImageWithName(fmt::format("{:04d}.jpg", i));
    ASSERT_NE(image, nullptr);
    EXPECT_EQ(image->image_id, static_cast<image_t>(i + 1));
    ExpectPose(*image, MakeView(i));
  }
}

TEST(GtStrecha, DifferentIntrinsicsGiveOneCameraEach) {
  const auto dir = testing::MakeScratchDir();
  WriteText(dir / "a.camera", StrechaCamera(MakeView(0, 800)));
  WriteText(dir / "b.camera", StrechaCamera(MakeView(1, 900)));
  const Reconstruction rec = ImportStrecha(dir, GtImportOptions());
  EXPECT_EQ(rec.Cameras().size(), 2u);
  EXPECT_EQ(rec.CameraOf(*rec.FindImageWithName("b")).params[0], 900.0);
}

TEST(GtStrecha, BadInput) {
  const auto dir = testing::MakeScratchDir();
  ExpectError([&] { ImportStrecha(dir / "missing", GtImportOptions()); },
              "missing: no such file or directory");
  ExpectError([&] { ImportStrecha(dir, GtImportOptions()); }, "no *.camera files found");
  std::string text = StrechaCamera(MakeView(0));
  text.replace(text.find("808"), 3, "8x8");
  WriteText(dir / "bad" / "0.camera", text);
  ExpectError([&] { ImportStrecha(dir / "bad", GtImportOptions()); },
              "0.camera:2: '8x8' is not a finite number");
  text = StrechaCamera(MakeView(0));
  text.replace(text.find("808"), 3, "nan");
  WriteText(dir / "nan" / "0.camera", text);
  ExpectError([&] { ImportStrecha(dir / "nan", GtImportOptions()); },
              "0.camera:2: 'nan' is not a finite number");
  WriteText(dir / "short" / "0.camera", "1 0 0\n0 1 0\n");
  ExpectError([&] { ImportStrecha(dir / "short", GtImportOptions()); }, "expected 9 lines");
  // A size beyond any integer type (a fuzzer finding: the cast was undefined).
  for (const char* size : {"1e30 480", "640 0", "640.5 480"}) {
    text = StrechaCamera(MakeView(0));
    text.replace(text.find("640 480"), 7, size);
    WriteText(dir / "size" / "0.camera", text);
    ExpectError([&] { ImportStrecha(dir / "size", GtImportOptions()); },
                "0.camera:9: invalid image size");
  }
}

TEST(GtMiddlebury, ImportsParFileAndReportsBadLines) {
  const auto dir = testing::MakeScratchDir();
  std::string par = "2\n";
  for (int i = 0; i < 2; ++i) {
    const TrueView v = MakeView(i);
    par += fmt::format("img{}.png ", i);
    for (int r = 0; r < 3; ++r) par += Row(v.K.row(r)).substr(0, Row(v.K.row(r)).size() - 1);
    for (int r = 0; r < 3; ++r) par += Row(v.R.row(r)).substr(0, Row(v.R.row(r)).size() - 1);
    par += Row(v.t.transpose());
    WritePngHeader(dir / fmt::format("img{}.png", i), 640, 480);
  }
  WriteText(dir / "x_par.txt", par);
  const Reconstruction rec = ImportMiddlebury(dir, GtImportOptions());
  ASSERT_EQ(rec.Images().size(), 2u);
  ExpectPose(*rec.FindImageWithName("img1.png"), MakeView(1));
  EXPECT_EQ(rec.Cameras().at(1).height, 480u);

  WriteText(dir / "count" / "x_par.txt", "3\n" + par.substr(2));
  ExpectError([&] { ImportMiddlebury(dir / "count", GtImportOptions()); },
              "declares 3 images but has 2");
  std::string bad = par;
  bad.insert(bad.rfind('\n', bad.size() - 2), " 7");  // 23 values on line 2.
  WriteText(dir / "bad" / "y_par.txt", bad);
  ExpectError([&] { ImportMiddlebury(dir / "bad", GtImportOptions()); },
              "y_par.txt:2: expected 22 values, found 23");
  std::filesystem::create_directories(dir / "none");
  ExpectError([&] { ImportMiddlebury(dir / "none", GtImportOptions()); }, "no *_par.txt file");
}

TEST(GtProjMatrix, ImportsAndMatchesImageNames) {
  const auto dir = testing::MakeScratchDir();
  for (int i = 0; i < 3; ++i) {
    std::string text;
    const Matrix3x4d P = (i == 1 ? -0.01 : 1.0) * MakeView(i).P();
    for (int r = 0; r < 3; ++r) text += Row(P.row(r));
    WriteText(dir / "cameras" / fmt::format("{:03d}.projmatrix", i), text);
    WritePngHeader(dir / "images" / fmt::format("{:03d}.png", i), 640, 480);
  }
  const Reconstruction rec = ImportProjMatrix(dir, GtImportOptions());
  ASSERT_EQ(rec.Images().size(), 3u);
  EXPECT_EQ(rec.Cameras().size(), 1u);
  for (int i = 0; i < 3; ++i) {
    ExpectPose(*rec.FindImageWithName(fmt::format("{:03d}.png", i)), MakeView(i));
  }
  WriteText(dir / "cameras" / "009.projmatrix", "1 0 0 0\n0 1 0 0\n1 1 0 0\n");
  ExpectError([&] { ImportProjMatrix(dir, GtImportOptions()); },
              "009.projmatrix: singular projection matrix");
  WriteText(dir / "cameras" / "009.projmatrix", "1 0 0 0\n0 1 0 0\n");
  ExpectError([&] { ImportProjMatrix(dir, GtImportOptions()); }, "expected 3 rows");
}

TEST(GtFormat, Names) {
  EXPECT_EQ(GtFormatFromName("NeRF"), GtFormat::kNerf);
  EXPECT_EQ(GtFormatName(GtFormat::kProjMatrix), "projmatrix");
  ExpectError([] { GtFormatFromName("bundler"); }, "unknown ground-truth format 'bundler'");
}

TEST(GtImageSize, ReadsPngAndJpegHeaders) {
  const auto dir = testing::MakeScratchDir();
  WritePngHeader(dir / "a.png", 123, 45);
  EXPECT_EQ(ReadImageSize(dir / "a.png").width, 123u);
  // SOI, an APP0 segment, then SOF0 with height 200 and width 300.
  const std::string jpeg = std::string(
                               "\xFF\xD8\xFF\xE0\x00\x04\x00\x00\xFF\xC0\x00\x11\x08"
                               "\x00\xC8\x01\x2C\x03",
                               18) +
                           std::string(12, '\0');
  WriteText(dir / "b.jpg", jpeg);
  const ImageSize size = ReadImageSize(dir / "b.jpg");
  EXPECT_EQ(size.width, 300u);
  EXPECT_EQ(size.height, 200u);
  WriteText(dir / "c.png", "GIF89a................");
  ExpectError([&] { ReadImageSize(dir / "c.png"); }, "c.png: not a PNG or JPEG image");
}

}  // namespace
}  // namespace densesfm
