#include "densesfm/pipeline/reregistration.h"

#include <algorithm>
#include <map>
#include <set>
#include <string>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "densesfm/matching/image_loader.h"
#include "densesfm/pipeline/initial_sfm.h"
#include "densesfm/pipeline/photometric_check.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

namespace fs = std::filesystem;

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

// Why the registered image's pose fails the photometric check; empty when
// it passes.
std::string PhotometricDoubt(const ReregistrationOptions& options, const fs::path& image_dir,
                             const UnregisteredImage& candidate, const Reconstruction& model) {
  const std::optional<MatchImage> pixels =
      LoadMatchImage(image_dir, candidate.name, options.max_image_size);
  if (!pixels) return "cannot read the image for the photometric check";
  const Image& image = model.GetImage(candidate.image_id);
  const double scale = static_cast<double>(pixels->OriginalSize().width) / pixels->image.cols;
  const PhotometricScore score = ScorePosePhotometrically(
      model, model.CameraOf(image), image.cam_from_world, pixels->image, scale);
  spdlog::debug("re-registration: {}: photometric correlation {:.3f}, contrast {:.3f}",
                candidate.name, score.correlation, score.contrast);
  if (score.Passes(options.min_photometric_correlation, options.min_photometric_contrast)) {
    return {};
  }
  return fmt::format(
      "pose fails the photometric check (correlation {:.2f}, contrast {:.2f}; need {:.2f} and "
      "{:.2f})",
      score.correlation, score.contrast, options.min_photometric_correlation,
      options.min_photometric_contrast);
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

void ReregistrationOptions::Check() const {
  registration.Check();
  DENSESFM_CHECK_OPTION("reregistration",
                        min_photometric_correlation <= 1.0 && min_photometric_contrast <= 2.0);
  DENSESFM_CHECK_OPTION("reregistration", max_image_size >= 64);
}

ImageRegistrationSummary ReregisterMissingImages(
    const ReregistrationOptions& options, const fs::path& image_dir,
    const std::vector<ListedImage>& images,
    const std::function<std::vector<PairMatches>()>& load_matches, Reconstruction* model) {
  options.Check();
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
  RegistrationCheck check;
  if (options.photometric_check) {
    check = [&](const UnregisteredImage& image, const Reconstruction& with_image) {
      return PhotometricDoubt(options, image_dir, image, with_image);
    };
  }
  return RegisterImages(options.registration, missing, ToCoordinatePairs(matches, id_of_name),
                        model, check);
}

ReregistrationResult ReregisterAndAdjust(
    const ReregistrationOptions& options, const fs::path& image_dir,
    const std::vector<ListedImage>& images,
    const std::function<std::vector<PairMatches>()>& load_matches,
    const BundleAdjustmentOptions* ba, Reconstruction* model) {
  ReregistrationResult result;
  result.registration = ReregisterMissingImages(options, image_dir, images, load_matches, model);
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
