#pragma once
// Re-registration of the listed images that a model lacks, from the stored
// matches (the release's image_registrator after refinement iteration 0).

#include <filesystem>
#include <functional>
#include <vector>

#include "densesfm/ba/bundle_adjustment.h"
#include "densesfm/matching/match_store.h"
#include "densesfm/pipeline/image_list.h"
#include "densesfm/sfm/image_registration.h"

namespace densesfm {

// The listed images the model lacks, with fresh ids after the model's largest
// and the camera each would take (see ReregisterMissingImages).
std::vector<UnregisteredImage> ListMissingImages(const std::vector<ListedImage>& images,
                                                 const Reconstruction& model);

struct ReregistrationOptions {
  ImageRegistrationOptions registration;
  // A registered pose must also pass the photometric check
  // (photometric_check.h) at these bounds, on the image at max_image_size:
  // dense matches of a pair whose two-view geometry was wrong agree with a
  // wrong pose as well as the right one's do with it. The contrast decides:
  // correct poses of the texture-poor dino views correlate as little as 0.07
  // but keep a contrast of 0.09, a wrong one 54 degrees off scores 0.03 and
  // 0.01 (docs/BENCHMARKS.md, "Refinement").
  bool photometric_check = true;
  double min_photometric_correlation = 0.0;
  double min_photometric_contrast = 0.05;
  int max_image_size = 840;  // The matching resolution.
  void Check() const;
};

// Each missing image takes the camera of a registered image in the same
// folder with the same size, else the model's only camera when the sizes
// agree; otherwise it has no intrinsics and fails. New images get ids after
// the model's largest. load_matches is called only when an image is missing;
// image_dir holds the listed images (for the photometric check).
ImageRegistrationSummary ReregisterMissingImages(
    const ReregistrationOptions& options, const std::filesystem::path& image_dir,
    const std::vector<ListedImage>& images,
    const std::function<std::vector<PairMatches>()>& load_matches, Reconstruction* model);

struct ReregistrationResult {
  ImageRegistrationSummary registration;
  bool adjusted = false;
  BundleAdjustmentSummary bundle_adjustment;  // When adjusted.
};

// ReregisterMissingImages, logged, then one bundle adjustment with `ba` (when
// given) if an image registered: the new poses are PnP estimates. Used by
// reconstruct and `densesfm refine --matches` after refinement iteration 1.
ReregistrationResult ReregisterAndAdjust(
    const ReregistrationOptions& options, const std::filesystem::path& image_dir,
    const std::vector<ListedImage>& images,
    const std::function<std::vector<PairMatches>()>& load_matches,
    const BundleAdjustmentOptions* ba, Reconstruction* model);

}  // namespace densesfm
