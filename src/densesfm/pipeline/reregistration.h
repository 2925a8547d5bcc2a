#pragma once
// Re-registration of the listed images that a model lacks, from the stored
// matches (the release's image_registrator after refinement iteration 0).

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

// Each missing image takes the camera of a registered image in the same
// folder with the same size, else the model's only camera when the sizes
// agree; otherwise it has no intrinsics and fails. New images get ids after
// the model's largest. load_matches is called only when an image is missing.
ImageRegistrationSummary ReregisterMissingImages(
    const ImageRegistrationOptions& options, const std::vector<ListedImage>& images,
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
    const ImageRegistrationOptions& options, const std::vector<ListedImage>& images,
    const std::function<std::vector<PairMatches>()>& load_matches,
    const BundleAdjustmentOptions* ba, Reconstruction* model);

}  // namespace densesfm
