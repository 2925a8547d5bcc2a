#include "densesfm/pipeline/camera_setup.h"

#include <algorithm>
#include <cmath>
#include <tuple>

#include <fmt/format.h>

#include "densesfm/util/error.h"
#include "densesfm/util/string_util.h"

namespace densesfm {
namespace {

// The starting focal length of a camera first seen with `image`.
FocalGuess InitialFocalGuess(const CameraSetupOptions& options, const ListedImage& image) {
  if (const auto guess = ExifFocalGuess(image.exif, image.width, image.height)) return *guess;
  return {options.default_focal_factor * static_cast<double>(std::max(image.width, image.height)),
          FocalSource::kDefault};
}

}  // namespace

std::string CameraFocalPrior::Report() const {
  std::string text = fmt::format("camera {} ({}x{}, {} image{}): focal {:.1f} px from {}",
                                 camera_id, width, height, num_images, num_images == 1 ? "" : "s",
                                 focal_px, FocalSourceName(source));
  if (source == FocalSource::kExif35mm || source == FocalSource::kExifSensorTable) {
    // "Canon EOS 6D" rather than "Canon Canon EOS 6D": models often repeat the make.
    std::string device = ToLower(model).starts_with(ToLower(make)) ? model : make + " " + model;
    device = std::string(Trim(device));
    text += fmt::format(" ({}{}{})", image, device.empty() ? "" : ", ", device);
  }
  if (num_images_other_focal > 0) {
    text += fmt::format("; {} image(s) of it record another focal length", num_images_other_focal);
  }
  if (!unreadable_exif.empty()) {
    text += fmt::format("; unreadable EXIF in {} image(s), e.g. {}", unreadable_exif.size(),
                        unreadable_exif.front());
  }
  return text;
}

void CameraSetupOptions::Check() const {
  const CameraModelId id = CameraModelNameToId(camera_model);
  if (id == CameraModelId::kInvalid) {
    ThrowError(
        "unknown camera model '{}' (use SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, "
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
      case CameraSetupOptions::Sharing::kSingle: key = {"", 0, 0}; break;
      case CameraSetupOptions::Sharing::kPerImage: key = {image.name, 0, 0}; break;
    }
    auto it = groups.find(key);
    if (it == groups.end()) {
      const auto id = static_cast<camera_t>(setup.cameras.size() + 1);
      const FocalGuess guess = InitialFocalGuess(options, image);
      Camera camera = Camera::Create(id, model, guess.focal_px, image.width, image.height);
      CameraFocalPrior prior;
      prior.camera_id = id;
      prior.width = image.width;
      prior.height = image.height;
      prior.image = image.name;
      prior.source = guess.source;
      if (guess.source != FocalSource::kDefault) {
        prior.make = image.exif.make;
        prior.model = image.exif.model;
      }
      if (setup.intrinsics_known) {
        // Given parameters override EXIF.
        camera.params = options.camera_params;
        prior.source = FocalSource::kCameraParams;
        prior.make.clear();
        prior.model.clear();
      }
      prior.focal_px = camera.MeanFocalLength();
      setup.cameras.push_back(camera);
      setup.focal_priors.push_back(prior);
      it = groups.emplace(key, id).first;
    } else {
      const Camera& shared = setup.cameras[it->second - 1];
      if (options.sharing == CameraSetupOptions::Sharing::kSingle &&
          (shared.width != image.width || shared.height != image.height)) {
        ThrowError(
            "{}: size {}x{} differs from {}x{} of the first image; a single camera needs "
            "one image size",
            image.name, image.width, image.height, shared.width, shared.height);
      }
    }
    const camera_t camera_id = it->second;
    setup.camera_of_image[image.name] = camera_id;
    CameraFocalPrior& prior = setup.focal_priors[camera_id - 1];
    ++prior.num_images;
    // Given parameters make the photos' EXIF irrelevant.
    if (prior.source == FocalSource::kCameraParams) continue;
    if (!image.exif.problem.empty()) {
      prior.unreadable_exif.push_back(fmt::format("{} ({})", image.name, image.exif.problem));
    }
    if (prior.image == image.name) continue;
    // A camera first seen without an EXIF focal length takes that of the
    // first of its images that has one.
    const auto exif = ExifFocalGuess(image.exif, image.width, image.height);
    if (!exif) continue;
    if (prior.source == FocalSource::kDefault) {
      Camera& camera = setup.cameras[camera_id - 1];
      camera = Camera::Create(camera_id, model, exif->focal_px, camera.width, camera.height);
      prior.focal_px = camera.MeanFocalLength();
      prior.source = exif->source;
      prior.image = image.name;
      prior.make = image.exif.make;
      prior.model = image.exif.model;
    } else if (std::abs(exif->focal_px - prior.focal_px) > 0.01 * prior.focal_px) {
      ++prior.num_images_other_focal;
    }
  }
  return setup;
}

}  // namespace densesfm
