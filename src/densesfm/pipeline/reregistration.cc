#include "densesfm/pipeline/reregistration.h"

#include <algorithm>
#include <map>
#include <set>
#include <string>

#include <spdlog/spdlog.h>

#include "densesfm/pipeline/initial_sfm.h"

namespace densesfm {
namespace {

std::string FolderOf(const std::string& name) {
  const size_t slash = name.rfind('/');
  return slash == std::string::npos ? std::string() : name.substr(0, slash);
}

camera_t CameraFor(const ListedImage& image, const Reconstruction& model) {
  for (const auto& [id, registered] : model.Images()) {
    const Camera& camera = model.CameraOf(registered);
    if (FolderOf(registered.name) == image.folder && camera.width == image.width &&
        camera.height == image.height) {
      return registered.camera_id;
    }
  }
  if (model.Cameras().size() == 1) {
    const Camera& only = model.Cameras().begin()->second;
    if (only.width == image.width && only.height == image.height) return only.camera_id;
  }
  return kInvalidCameraId;
}

}  // namespace

std::vector<UnregisteredImage> ListMissingImages(const std::vector<ListedImage>& images,
                                                 const Reconstruction& model) {
  std::set<std::string> registered;
  image_t next_id = 1;
  for (const auto& [id, image] : model.Images()) {
    registered.insert(image.name);
    next_id = std::max(next_id, id + 1);
  }
  std::vector<UnregisteredImage> missing;
  for (const ListedImage& image : images) {
    if (!registered.insert(image.name).second) continue;
    missing.push_back({next_id++, image.name, CameraFor(image, model)});
  }
  return missing;
}

ImageRegistrationSummary ReregisterMissingImages(
    const ImageRegistrationOptions& options, const std::vector<ListedImage>& images,
    const std::function<std::vector<PairMatches>()>& load_matches, Reconstruction* model) {
  const std::vector<UnregisteredImage> missing = ListMissingImages(images, *model);
  std::map<std::string, image_t> id_of_name;
  for (const auto& [id, image] : model->Images()) id_of_name[image.name] = id;
  for (const UnregisteredImage& image : missing) id_of_name[image.name] = image.image_id;
  if (missing.empty()) return {};
  // Only pairs with a missing image can link one.
  std::set<std::string> missing_names;
  for (const UnregisteredImage& image : missing) missing_names.insert(image.name);
  std::vector<PairMatches> matches = load_matches();
  std::erase_if(matches, [&](const PairMatches& pair) {
    return missing_names.count(pair.name_a) == 0 && missing_names.count(pair.name_b) == 0;
  });
  return RegisterImages(options, missing, ToCoordinatePairs(matches, id_of_name), model);
}

ReregistrationResult ReregisterAndAdjust(
    const ImageRegistrationOptions& options, const std::vector<ListedImage>& images,
    const std::function<std::vector<PairMatches>()>& load_matches,
    const BundleAdjustmentOptions* ba, Reconstruction* model) {
  ReregistrationResult result;
  result.registration = ReregisterMissingImages(options, images, load_matches, model);
  if (result.registration.num_candidates == 0) return result;
  spdlog::info("{}", result.registration.Report());
  if (ba != nullptr && !result.registration.registered.empty()) {
    result.bundle_adjustment = RunBundleAdjustment(*ba, model);
    result.adjusted = true;
    spdlog::info("re-registration BA: {}", result.bundle_adjustment.Report());
  }
  return result;
}

}  // namespace densesfm
