#pragma once
// Procedural scenes with exact ground truth, rendered by ray casting: textured
// planes, boxes and spheres (plus an optional occluder) seen by N cameras on an
// orbit or a forward path. Textures are functions of the 3D surface point, so a
// GT point projects onto the same texture in every view. Deterministic from
// the seed. Every stage tests against these scenes.

#include <filesystem>
#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "densesfm/io/ply.h"
#include "densesfm/scene/reconstruction.h"

namespace densesfm {

struct SyntheticSceneOptions {
  enum class CameraPath { kOrbit, kForward };

  int num_images = 6;
  int width = 320;
  int height = 240;
  double focal_length = 300.0;  // Pixels; PINHOLE camera, principal point at centre.
  CameraPath camera_path = CameraPath::kOrbit;
  double orbit_radius = 5.0;        // Distance of the cameras from the scene centre.
  double orbit_arc_degrees = 60.0;  // Total arc covered by the orbit.
  double forward_distance = 1.5;    // Total travel along the forward path.
  // Texture contrast in [0, 1]: 1 is strong photo-like texture, 0.04 is
  // texture-poor (smooth shading only), 0 is flat albedo.
  double texture_contrast = 1.0;
  bool add_occluder = true;
  int supersampling = 2;      // Rays per pixel along each axis (anti-aliasing).
  double noise_sigma = 0.0;   // Gaussian image noise in grey levels (0..255).
  int num_gt_points = 20000;  // Surface samples written as the GT point cloud.
  uint64_t seed = 0;

  void Check() const;
};

struct SyntheticView {
  image_t image_id = kInvalidImageId;
  cv::Mat image;  // CV_8UC3, BGR (as OpenCV reads and writes images).
  cv::Mat depth;  // CV_32F, camera-space z of the surface at each pixel centre; 0 = no surface.
};

class SyntheticScene {
 public:
  // Cameras and GT poses; no 3D points.
  const Reconstruction& model() const { return model_; }
  const std::vector<SyntheticView>& views() const { return views_; }
  // Surface samples (area-weighted; with colours and outward normals) of the
  // visible scene surfaces (parts inside another solid are left out).
  const PointCloud& gt_points() const { return gt_points_; }

  // First surface hit of the ray through pixel xy (COLMAP convention) of an image.
  std::optional<Eigen::Vector3d> CastRay(image_t image_id, const Eigen::Vector2d& xy) const;
  // True when the world point lies in front of the camera, inside the image
  // and is not hidden by other geometry (relative tolerance on depth).
  bool IsVisible(image_t image_id, const Eigen::Vector3d& point) const;
  // As above: hidden when geometry is hit before (1 - relative_tolerance)
  // times the distance to the point.
  bool IsVisible(image_t image_id, const Eigen::Vector3d& point, double relative_tolerance) const;
  static constexpr double kDefaultVisibilityTolerance = 1e-4;
  // Where pixel xy_a of image_a lands in image_b, if that surface point is
  // visible there.
  std::optional<Eigen::Vector2d> Correspondence(image_t image_a, image_t image_b,
                                                const Eigen::Vector2d& xy_a) const;

  // Writes DIR/images/*.png, DIR/sparse/ (GT COLMAP text model, empty points),
  // DIR/depth/<name>.bin (COLMAP depth-map format, see depth_map.h) and
  // DIR/gt-points.ply (with colours and normals). <name> is the image name in
  // the model ("view_000.png"), so depth maps are e.g. depth/view_000.png.bin.
  void Write(const std::filesystem::path& dir) const;

 private:
  friend SyntheticScene GenerateSyntheticScene(const SyntheticSceneOptions& options);
  struct Geometry;
  std::shared_ptr<const Geometry> geometry_;
  Reconstruction model_;
  std::vector<SyntheticView> views_;
  PointCloud gt_points_;
};

SyntheticScene GenerateSyntheticScene(const SyntheticSceneOptions& options);

}  // namespace densesfm
