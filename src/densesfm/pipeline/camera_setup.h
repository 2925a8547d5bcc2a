#pragma once
// Intrinsics for images whose poses are unknown: either unknown (a focal
// guess, refined by mapping and BA) or given by the user
// (--camera-model PINHOLE --camera-params fx,fy,cx,cy), optionally fixed.
// The guess is COLMAP's: from the EXIF focal length of the camera's photos
// where they carry one (exif_focal.h), else a factor times the longer side.

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "densesfm/pipeline/exif_focal.h"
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

// How one camera's starting focal length was chosen.
struct CameraFocalPrior {
  camera_t camera_id = 0;
  uint64_t width = 0;
  uint64_t height = 0;
  size_t num_images = 0;
  double focal_px = 0.0;  // Mean focal length of the starting parameters.
  FocalSource source = FocalSource::kDefault;
  // The image whose EXIF gave the focal length (else the camera's first).
  std::string image;
  std::string make, model;  // That image's EXIF camera, if any.
  // Images of the camera whose own EXIF focal length differs from focal_px
  // by more than 1 % (zoom lenses sharing one camera).
  size_t num_images_other_focal = 0;
  // "name (problem)" of each image of the camera whose EXIF could not be
  // read; the guess is made without them.
  std::vector<std::string> unreadable_exif;

  // One line for the log, e.g. "camera 1 (640x480, 12 images): focal 1600.0
  // px from exif-35mm (IMG_0001.JPG, Canon EOS 5D)".
  std::string Report() const;
};

struct CameraSetup {
  std::vector<Camera> cameras;  // camera_id 1..N
  std::map<std::string, camera_t> camera_of_image;
  bool intrinsics_known = false;               // User-given parameters.
  std::vector<CameraFocalPrior> focal_priors;  // One per camera, in camera order.
};

// Throws Error for an unknown model, a wrong parameter count, or kSingle
// with images of different sizes.
CameraSetup SetUpCameras(const CameraSetupOptions& options, const std::vector<ListedImage>& images);

}  // namespace densesfm
