#pragma once
// Error of a model's 2D observations against the exact correspondences that
// GT depth maps give (known poses and intrinsics): observation a of a track,
// lifted to the GT surface with its view's depth, projects into view b at the
// exact position of the same surface point; its distance to the track's
// observation in b is the pair's error. An observation's error is the median
// over its track's other observations, so one bad partner does not decide it.
// Pairs whose surface point is hidden in b (depth test) or whose lift falls on
// a depth edge are not scored.

#include <cstddef>
#include <filesystem>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "densesfm/scene/reconstruction.h"

namespace densesfm {

// z-depth along the camera axis at pixel centres, row-major; 0 = no surface.
struct DepthMap {
  int width = 0;
  int height = 0;
  std::vector<float> depth;
  // Bilinear depth at image position xy (pixel centres at +0.5); false off
  // the map, on a hole, or where the four samples differ by more than
  // `max_relative_step` of their mean (a depth edge).
  bool Sample(const Eigen::Vector2d& xy, double max_relative_step, double* z) const;
};

// Reads a float32 or float64 2-D .npy file. Throws Error naming the file.
DepthMap ReadDepthMapNpy(const std::filesystem::path& path);

struct ObservationEvalOptions {
  // Pair scored only when the lifted point's depth in b agrees with b's depth
  // map to within this fraction of it (visibility).
  double max_relative_depth_difference = 0.01;
  double max_relative_depth_step = 0.02;  // See DepthMap::Sample.
  std::vector<double> thresholds_px = {0.5, 1.0, 2.0, 4.0};
  void Check() const;
};

struct ObservationError {
  std::string image_name;
  point2D_t point2D_idx = kInvalidPoint2DIdx;
  point3D_t point3D_id = kInvalidPoint3DId;
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();  // The observation.
  double error_px = 0.0;
};

struct ObservationEvaluation {
  size_t num_observations = 0;  // In tracks of >= 2 views.
  size_t num_scored = 0;
  double mean_px = 0.0;
  double median_px = 0.0;
  std::vector<double> thresholds_px;
  std::vector<double> fraction_within;   // Of the scored ones, per threshold.
  std::vector<ObservationError> errors;  // One per scored observation.
};

// `model`'s tracks scored with `gt`'s cameras and poses (images matched by
// name); depth_maps by image name. Images without a GT pose or depth map are
// not scored.
ObservationEvaluation EvaluateObservations(const Reconstruction& model, const Reconstruction& gt,
                                           const std::map<std::string, DepthMap>& depth_maps,
                                           const ObservationEvalOptions& options = {});

// The same observations (image name and point2D index) in two evaluations,
// split into those that moved by more than `moved_px` and the rest.
struct ObservationChange {
  size_t num_common = 0;
  size_t num_moved = 0;
  size_t num_improved = 0;  // Moved and error lower by > 0.05 px.
  size_t num_worsened = 0;  // Moved and error higher by > 0.05 px.
  double mean_before_moved_px = 0.0;
  double mean_after_moved_px = 0.0;
  double mean_before_unmoved_px = 0.0;
  double mean_after_unmoved_px = 0.0;
};
ObservationChange CompareObservations(const ObservationEvaluation& before,
                                      const ObservationEvaluation& after, double moved_px = 0.05);

}  // namespace densesfm
