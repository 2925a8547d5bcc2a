#pragma once
// Intrinsics for images whose poses are unknown: either unknown (COLMAP-style
// focal guess, refined by mapping and BA) or given by the user
// (--camera-model PINHOLE --camera-params fx,fy,cx,cy), optionally fixed.

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "densesfm/pipeline/image_list.h"
#include "densesfm/scene/camera.h"

namespace densesfm {

struct CameraSetupOptions {
  enum class Sharing { kPerFolder, kSingle, kPerImage };

  std::string camera_model = "SIMPLE_RADIAL";
  // Empty: unknown intrinsics. Otherwise exactly the model's parameters.
  std::vector<double> camera_params;
  // Images in one folder with one size share a camera (one device), unless
  // kSingle (all images, must share a size) or kPerImage.
  Sharing sharing = Sharing::kPerFolder;
  // Focal-length guess for unknown intrinsics, times the longer image side
  // (COLMAP's default 1.2).
  double default_focal_factor = 1.2;

  void Check() const;
};

struct CameraSetup {
  std::vector<Camera> cameras;                   // camera_id 1..N
  std::map<std::string, camera_t> camera_of_image;
  bool intrinsics_known = false;                 // User-given parameters.
};

// Throws Error for an unknown model, a wrong parameter count, or kSingle
// with images of different sizes.
CameraSetup SetUpCameras(const CameraSetupOptions& options, const std::vector<ListedImage>& images);

}  // namespace densesfm
