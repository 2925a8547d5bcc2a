#include "densesfm/eval/model_stats.h"

namespace densesfm {

ModelStatistics ComputeModelStatistics(const Reconstruction& reconstruction) {
  ModelStatistics stats;
  stats.num_cameras = reconstruction.Cameras().size();
  stats.num_registered_images = reconstruction.Images().size();
  stats.num_points3D = reconstruction.Points3D().size();
  stats.num_observations = reconstruction.NumObservations();
  stats.mean_track_length = reconstruction.MeanTrackLength();
  stats.track_length_histogram = reconstruction.TrackLengthHistogram();
  stats.mean_reprojection_error = reconstruction.ComputeMeanReprojectionError();
  if (stats.num_registered_images > 0) {
    stats.mean_observations_per_image = static_cast<double>(stats.num_observations) /
                                        static_cast<double>(stats.num_registered_images);
  }

  // Median from the histogram: the lengths at sorted positions (n-1)/2 and n/2.
  const size_t n = stats.num_points3D;
  if (n > 0) {
    const size_t lower_rank = (n - 1) / 2, upper_rank = n / 2;
    size_t seen = 0;
    double lower = 0.0, upper = 0.0;
    for (const auto& [length, count] : stats.track_length_histogram) {
      if (seen <= lower_rank && lower_rank < seen + count) lower = static_cast<double>(length);
      if (seen <= upper_rank && upper_rank < seen + count) {
        upper = static_cast<double>(length);
        break;
      }
      seen += count;
    }
    stats.median_track_length = 0.5 * (lower + upper);
  }

  for (const auto& [id, image] : reconstruction.Images()) {
    stats.observations_per_image.push_back(
        {id, image.name, image.NumPoints3D(), image.points2D.size()});
  }
  return stats;
}

}  // namespace densesfm
