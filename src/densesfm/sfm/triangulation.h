#pragma once
// Multi-view triangulation of tracks with known poses and intrinsics: DLT on
// normalised (undistorted) coordinates, a robust choice of the inlier views,
// then Gauss-Newton refinement of the pixel reprojection error.

#include <functional>
#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/reconstruction.h"
#include "densesfm/sfm/track_builder.h"

namespace densesfm {

struct TriangulationOptions {
  double max_reproj_error = 4.0;  // Pixels; observations above are outliers.
  // Largest ray angle of the track must reach this (degrees). Forward-moving
  // sequences (driving scenes, as reported for DFSfM) have small angles near the
  // focus of expansion and lose the centre of the image at this threshold;
  // relax it (e.g. 0.5) there.
  double min_tri_angle_deg = 1.5;
  int min_track_length = 2;  // Inlier views required.
  bool refine = true;        // Non-linear refinement after DLT.
  // Tracks up to this length try every view pair as the initial estimate;
  // longer ones sample this many pairs (deterministically per track).
  int max_exhaustive_track_length = 12;
  int num_sampled_pairs = 64;

  void Check() const;
};

struct TriangulationSummary {
  size_t num_tracks = 0;
  size_t num_points = 0;                // Points added.
  size_t num_observations = 0;          // Observations added (inliers).
  size_t num_outlier_observations = 0;  // Observations of added points left out.
  size_t num_rejected_short = 0;        // Fewer than min_track_length views in the model.
  size_t num_rejected_cheirality = 0;   // No view pair with the point in front of both.
  size_t num_rejected_angle = 0;        // Too small a triangulation angle.
  size_t num_rejected_error = 0;        // Too few views within max_reproj_error.
  size_t num_skipped_observations = 0;  // In images that are not in the model.
};

// Colour of a point from one of its observations (e.g. sampled from the image).
using PointColorFn = std::function<Vector3ub(image_t image_id, const Eigen::Vector2d& xy)>;

// Linear triangulation from normalised coordinates (X/Z, Y/Z) and poses.
// Returns false when the solution is degenerate (point at infinity).
bool TriangulateDlt(const std::vector<Rigid3d>& cams_from_world,
                    const std::vector<Eigen::Vector2d>& normalized, Eigen::Vector3d* xyz);

// Triangulates each track against the model's poses and cameras (which stay
// unchanged); for every accepted track, appends the inlier observations to
// the images' points2D and adds a Point3D. Tracks with two observations in
// one image throw Error.
TriangulationSummary TriangulateTracks(const TriangulationOptions& options,
                                       const std::vector<Track>& tracks,
                                       Reconstruction* reconstruction,
                                       const PointColorFn& color = {});

}  // namespace densesfm
