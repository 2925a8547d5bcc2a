#pragma once
// Track extension via Gaussian-splatting visibility (paper §3.2, Eq. 3-4): a
// point whose SfM Gaussian is visible (max alpha*T > epsilon_v) in an image
// outside its track gets the projection there as a new observation, if it is
// inside the image, in front of the camera and geometrically consistent with
// every original observation under the initial poses (Sampson distance on
// undistorted pixels). At most one new observation per image per track.

#include <map>
#include <vector>

#include "densesfm/scene/reconstruction.h"
#include "densesfm/splatting/gaussians.h"
#include "densesfm/splatting/visibility.h"

namespace densesfm {

struct TrackExtensionOptions {
  VisibilityOptions visibility;
  double max_sampson_error_px = 4.0;  // Against each original observation.
  // Longest track extension makes (original observations included). Views
  // are visited in farthest-camera order when there are more images than
  // this, so a capped track keeps views from all around its point. Refinement
  // and bundle adjustment grow with the observations, and on hundreds of
  // images a visible point would otherwise gain a hundred; the shared scenes
  // have at most 31 views and are not capped. 0: no limit.
  int max_track_length = 40;
  void Check() const;
};

struct TrackExtensionReport {
  size_t num_points = 0;
  size_t visible_candidates = 0;   // (point, image) pairs visible outside the track.
  size_t rejected_projection = 0;  // Behind the camera or outside the image.
  size_t rejected_geometry = 0;    // Failed the Sampson check.
  size_t observations_added = 0;
  size_t tracks_extended = 0;
  double mean_track_length_before = 0;
  double mean_track_length_after = 0;
  std::map<size_t, size_t> histogram_before;  // Track length -> points.
  std::map<size_t, size_t> histogram_after;
  double visibility_ms_per_view = 0;
};

// gaussians' fixed block must correspond to info.point_ids (as built by
// SfmGaussiansFromReconstruction on this reconstruction). If visibility_out
// is given, it receives the max alpha*T per (image in ascending id order,
// fixed Gaussian).
TrackExtensionReport ExtendTracks(const Gaussians& gaussians, const SfmGaussianInfo& info,
                                  const TrackExtensionOptions& options,
                                  Reconstruction* reconstruction,
                                  std::vector<std::vector<float>>* visibility_out = nullptr);

}  // namespace densesfm
