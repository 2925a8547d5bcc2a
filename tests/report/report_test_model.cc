#include "report_test_model.h"

#include <cmath>
#include <vector>

#include <Eigen/Geometry>

namespace densesfm::testing {

Reconstruction MakeReportTestModel(size_t num_images, size_t num_sphere_points) {
  Reconstruction model;
  constexpr uint64_t kWidth = 640, kHeight = 480;
  model.AddCamera(Camera::Create(1, CameraModelId::kPinhole, 500.0, kWidth, kHeight));

  // COLMAP-like world: +y is down, cameras 4 units out and slightly above.
  const double pi = std::acos(-1.0);
  for (size_t i = 0; i < num_images; ++i) {
    const double angle = 2.0 * pi * static_cast<double>(i) / static_cast<double>(num_images);
    const Eigen::Vector3d centre(4.0 * std::sin(angle), -1.0, -4.0 * std::cos(angle));
    const Eigen::Vector3d z = (-centre).normalized();
    const Eigen::Vector3d y = (Eigen::Vector3d::UnitY() - z * z.y()).normalized();
    const Eigen::Vector3d x = y.cross(z);
    Eigen::Matrix3d world_from_cam;
    world_from_cam << x, y, z;
    Image image;
    image.image_id = static_cast<image_t>(i + 1);
    image.name = "image_" + std::to_string(i + 1) + ".jpg";
    image.camera_id = 1;
    image.cam_from_world.rotation = Eigen::Quaterniond(world_from_cam.transpose());
    image.cam_from_world.translation = -(world_from_cam.transpose() * centre);
    model.AddImage(image);
  }

  std::vector<std::pair<Eigen::Vector3d, Vector3ub>> points;
  const double golden = pi * (3.0 - std::sqrt(5.0));
  for (size_t i = 0; i < num_sphere_points; ++i) {
    // Fibonacci sphere: even coverage, coloured by the normal.
    const double yy =
        1.0 - 2.0 * (static_cast<double>(i) + 0.5) / static_cast<double>(num_sphere_points);
    const double r = std::sqrt(1.0 - yy * yy);
    const double phi = golden * static_cast<double>(i);
    const Eigen::Vector3d n(r * std::cos(phi), yy, r * std::sin(phi));
    const Vector3ub color((n.x() * 0.5 + 0.5) * 255, (n.y() * 0.5 + 0.5) * 255,
                          (n.z() * 0.5 + 0.5) * 255);
    points.emplace_back(n, color);
  }
  for (int gx = 0; gx < 12; ++gx) {
    for (int gz = 0; gz < 12; ++gz) {
      const uint8_t shade = (gx + gz) % 2 == 0 ? 230 : 90;
      points.emplace_back(Eigen::Vector3d(-2.75 + 0.5 * gx, 1.2, -2.75 + 0.5 * gz),
                          Vector3ub(shade, shade, shade));
    }
  }

  for (const auto& [xyz, color] : points) {
    std::vector<TrackElement> track;
    for (auto& [id, image] : model.Images()) {
      Eigen::Vector2d xy;
      if (!model.CameraOf(image).ProjectPoint(image.cam_from_world * xyz, &xy)) continue;
      if (xy.x() < 0 || xy.y() < 0 || xy.x() > kWidth || xy.y() > kHeight) continue;
      // Keep the sphere's far side out, as a real matcher would.
      if (std::abs(xyz.norm() - 1.0) < 1e-9 && (image.ProjectionCenter() - xyz).dot(xyz) < 0)
        continue;
      Point2D p;
      p.xy = xy;
      model.GetImage(id).points2D.push_back(p);
      track.push_back({id, static_cast<point2D_t>(image.points2D.size() - 1)});
    }
    if (track.size() >= 2) model.AddPoint3D(xyz, track, color);
  }
  return model;
}

}  // namespace densesfm::testing
