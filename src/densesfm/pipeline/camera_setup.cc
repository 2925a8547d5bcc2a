#include "densesfm/pipeline/camera_setup.h"

#include <algorithm>
#include <tuple>

#include "densesfm/util/error.h"

namespace densesfm {

void CameraSetupOptions::Check() const {
  const CameraModelId id = CameraModelNameToId(camera_model);
  if (id == CameraModelId::kInvalid) {
    ThrowError("unknown camera model '{}' (use SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, "
               "OPENCV, OPENCV_FISHEYE or FULL_OPENCV)",
               camera_model);
  }
  if (!camera_params.empty() &&
      static_cast<int>(camera_params.size()) != CameraModelNumParams(id)) {
    Camera probe = Camera::Create(1, id, 1.0, 1, 1);
    ThrowError("--camera-params has {} values, {} needs {} ({})", camera_params.size(),
               camera_model, CameraModelNumParams(id), probe.ParamsInfo());
  }
  DENSESFM_CHECK_OPTION("camera", default_focal_factor > 0);
}

CameraSetup SetUpCameras(const CameraSetupOptions& options,
                         const std::vector<ListedImage>& images) {
  options.Check();
  const CameraModelId model = CameraModelNameToId(options.camera_model);
  CameraSetup setup;
  setup.intrinsics_known = !options.camera_params.empty();
  std::map<std::tuple<std::string, uint64_t, uint64_t>, camera_t> groups;
  for (const ListedImage& image : images) {
    std::tuple<std::string, uint64_t, uint64_t> key;
    switch (options.sharing) {
      case CameraSetupOptions::Sharing::kPerFolder:
        key = {image.folder, image.width, image.height};
        break;
      case CameraSetupOptions::Sharing::kSingle:
        key = {"", 0, 0};
        break;
      case CameraSetupOptions::Sharing::kPerImage:
        key = {image.name, 0, 0};
        break;
    }
    auto it = groups.find(key);
    if (it == groups.end()) {
      const auto id = static_cast<camera_t>(setup.cameras.size() + 1);
      const double focal =
          options.default_focal_factor * static_cast<double>(std::max(image.width, image.height));
      Camera camera = Camera::Create(id, model, focal, image.width, image.height);
      if (setup.intrinsics_known) camera.params = options.camera_params;
      setup.cameras.push_back(camera);
      it = groups.emplace(key, id).first;
    } else if (options.sharing == CameraSetupOptions::Sharing::kSingle) {
      const Camera& shared = setup.cameras[it->second - 1];
      if (shared.width != image.width || shared.height != image.height) {
        ThrowError("{}: size {}x{} differs from {}x{} of the first image; a single camera needs "
                   "one image size",
                   image.name, image.width, image.height, shared.width, shared.height);
      }
    }
    setup.camera_of_image[image.name] = it->second;
  }
  return setup;
}

}  // namespace densesfm
