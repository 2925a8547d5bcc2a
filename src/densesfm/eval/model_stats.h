#pragma once
// Summary statistics of a model, as reported by COLMAP's model_analyzer and
// the paper's track-length table (supplementary §B.2).

#include <map>
#include <string>
#include <vector>

#include "densesfm/scene/reconstruction.h"

namespace densesfm {

struct ImageObservationCount {
  image_t image_id = kInvalidImageId;
  std::string name;
  size_t num_observations = 0;  // 2D points with a 3D point.
  size_t num_points2D = 0;
};

struct ModelStatistics {
  size_t num_cameras = 0;
  size_t num_registered_images = 0;
  size_t num_points3D = 0;
  size_t num_observations = 0;
  double mean_track_length = 0.0;                   // observations / points; 0 without points.
  double median_track_length = 0.0;                 // Mean of the middle two for even counts.
  std::map<size_t, size_t> track_length_histogram;  // length -> points
  double mean_reprojection_error = 0.0;             // Pixels, over all observations.
  double mean_observations_per_image = 0.0;         // observations / registered images.
  std::vector<ImageObservationCount> observations_per_image;  // Image ids ascending.
};

ModelStatistics ComputeModelStatistics(const Reconstruction& reconstruction);

}  // namespace densesfm
