#include "densesfm/io/io_test_util.h"

#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "densesfm/util/error.h"

namespace densesfm::io_testing {

Reconstruction MakeTestModel() {
  Reconstruction rec;
  Camera c1;
  c1.camera_id = 7;
  c1.model_id = CameraModelId::kSimpleRadial;
  c1.width = 640;
  c1.height = 480;
  c1.params = {512.125, 320.5, 240.25, -0.0123456789012345};
  Camera c2;
  c2.camera_id = 2;
  c2.model_id = CameraModelId::kPinhole;
  c2.width = 3072;
  c2.height = 2048;
  c2.params = {2759.48, 2764.16, 1520.69, 1006.81};
  Camera c3;
  c3.camera_id = 3;
  c3.model_id = CameraModelId::kOpenCV;
  c3.width = 1920;
  c3.height = 1080;
  c3.params = {1000.1, 1000.2, 960.3, 540.4, 0.1, -0.01, 1e-4, -2e-5};
  rec.AddCamera(c1);
  rec.AddCamera(c2);
  rec.AddCamera(c3);

  const camera_t camera_of[] = {7, 2, 3, 7};
  const image_t image_ids[] = {4, 1, 3, 2};
  for (int i = 0; i < 4; ++i) {
    Image image;
    image.image_id = image_ids[i];
    image.camera_id = camera_of[i];
    image.name = "img_" + std::to_string(image_ids[i]) + ".jpg";
    const Eigen::Vector3d axis = Eigen::Vector3d(0.3, -1.0 + i, 0.5).normalized();
    image.cam_from_world.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.1 + 0.3 * i, axis));
    image.cam_from_world.translation = Eigen::Vector3d(0.1 * i, -1.0 / 3.0, 4.0 + i);
    for (int k = 0; k < 6; ++k) {
      Point2D point;
      point.xy = Eigen::Vector2d(10.5 + 17.25 * k + i, 20.0 / 7.0 + 3.0 * k);
      image.points2D.push_back(point);
    }
    rec.AddImage(image);
  }
  // Tracks of different lengths; points2D 5 of every image stay unobserved.
  rec.AddPoint3D(Eigen::Vector3d(0.1, 0.2, 5.0), {{4, 0}, {1, 0}}, Vector3ub(255, 0, 12));
  rec.AddPoint3D(Eigen::Vector3d(-1.0 / 3.0, 0.5, 6.0), {{1, 1}, {3, 1}, {2, 2}},
                 Vector3ub(1, 2, 3));
  rec.AddPoint3D(Eigen::Vector3d(1e-300, -0.0, 7.5), {{4, 2}, {1, 2}, {3, 2}, {2, 4}},
                 Vector3ub(128, 64, 32));
  rec.AddPoint3D(Eigen::Vector3d(2.0, 1e10, 3.0), {{3, 3}, {2, 3}}, Vector3ub(0, 0, 0));
  rec.UpdatePoint3DErrors();
  return rec;
}

void ExpectModelsEqual(const Reconstruction& expected, const Reconstruction& actual,
                       double quat_tolerance) {
  ASSERT_EQ(expected.Cameras().size(), actual.Cameras().size());
  for (const auto& [id, camera] : expected.Cameras()) {
    const Camera* other = actual.Cameras().find(id);
    ASSERT_NE(other, nullptr) << "camera " << id;
    EXPECT_EQ(camera.model_id, other->model_id) << "camera " << id;
    EXPECT_EQ(camera.width, other->width) << "camera " << id;
    EXPECT_EQ(camera.height, other->height) << "camera " << id;
    EXPECT_EQ(camera.params, other->params) << "camera " << id;
  }
  ASSERT_EQ(expected.Images().size(), actual.Images().size());
  for (const auto& [id, image] : expected.Images()) {
    const Image* other = actual.Images().find(id);
    ASSERT_NE(other, nullptr) << "image " << id;
    EXPECT_EQ(image.name, other->name);
    EXPECT_EQ(image.camera_id, other->camera_id);
    for (int k = 0; k < 4; ++k) {
      EXPECT_NEAR(image.cam_from_world.rotation.coeffs()[k],
                  other->cam_from_world.rotation.coeffs()[k], quat_tolerance)
          << "image " << id;
    }
    EXPECT_EQ(image.cam_from_world.translation, other->cam_from_world.translation);
    ASSERT_EQ(image.points2D.size(), other->points2D.size()) << "image " << id;
    for (size_t k = 0; k < image.points2D.size(); ++k) {
      EXPECT_EQ(image.points2D[k].xy, other->points2D[k].xy) << "image " << id << " pt " << k;
      EXPECT_EQ(image.points2D[k].point3D_id, other->points2D[k].point3D_id);
    }
  }
  ASSERT_EQ(expected.Points3D().size(), actual.Points3D().size());
  for (const auto& [id, point] : expected.Points3D()) {
    const Point3D* other = actual.Points3D().find(id);
    ASSERT_NE(other, nullptr) << "point " << id;
    EXPECT_EQ(point.xyz, other->xyz) << "point " << id;
    EXPECT_EQ(point.color, other->color) << "point " << id;
    EXPECT_EQ(point.error, other->error) << "point " << id;
    EXPECT_EQ(point.track, other->track) << "point " << id;
  }
}

void ExpectErrorContains(const std::function<void()>& fn, const std::vector<std::string>& parts) {
  try {
    fn();
  } catch (const Error& e) {
    const std::string message = e.what();
    for (const std::string& part : parts) {
      EXPECT_NE(message.find(part), std::string::npos)
          << "message '" << message << "' lacks '" << part << "'";
    }
    return;
  }
  ADD_FAILURE() << "expected densesfm::Error containing '" << (parts.empty() ? "" : parts[0])
                << "'";
}

std::string ReadBytes(const std::filesystem::path& path) {
  std::ifstream file(path, std::ios::binary);
  std::ostringstream buffer;
  buffer << file.rdbuf();
  return buffer.str();
}

void WriteBytes(const std::filesystem::path& path, const std::string& bytes) {
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  file.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

}  // namespace densesfm::io_testing
