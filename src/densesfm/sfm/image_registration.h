#pragma once
// Registration of images that are not in a model (the release's
// image_registrator step after the first refinement iteration): the image's
// matches to registered images are linked to 3D points through the keypoints
// of those images, the pose is found by PnP RANSAC (OpenCV) and refined, and
// the inlier keypoints join the points' tracks. Bundle adjustment afterwards
// is the caller's.

#include <functional>
#include <string>
#include <vector>

#include "densesfm/scene/reconstruction.h"
#include "densesfm/sfm/track_builder.h"

namespace densesfm {

struct ImageRegistrationOptions {
  // Thresholds of the release's image_registrator call (docs/DESIGN.md, "Refinement").
  double max_error_px = 12.0;  // RANSAC inlier threshold.
  int min_num_inliers = 30;
  double min_inlier_ratio = 0.25;
  // A match links to a model keypoint of the registered image within this
  // distance (refinement moves keypoints by a few pixels).
  double max_keypoint_distance_px = 2.0;
  // Inliers kept as observations must reproject within this (the refiner's
  // filter threshold).
  double max_observation_error_px = 4.0;
  int ransac_iterations = 10000;
  double ransac_confidence = 0.9999;

  void Check() const;
};

// An image to register; its camera must be in the model (its intrinsics are
// used as they are).
struct UnregisteredImage {
  image_t image_id = kInvalidImageId;
  std::string name;
  camera_t camera_id = kInvalidCameraId;
};

struct ImageRegistrationSummary {
  size_t num_candidates = 0;
  std::vector<std::string> registered;
  std::vector<std::string> failed;  // "NAME: reason".
  size_t num_observations_added = 0;
  std::string Report() const;
};

// Camera pose from 2D-3D correspondences (pixels of `camera`, world points):
// OpenCV PnP RANSAC (AP3P) on undistorted coordinates at max_error_px, LM
// refinement on the RANSAC inliers and again on every correspondence within
// max_observation_error_px of that pose. `inliers` lists those last ones.
struct AbsolutePose {
  std::string failure;  // Empty on success.
  Rigid3d cam_from_world;
  std::vector<size_t> inliers;
  size_t num_ransac_inliers = 0;
  bool ok() const { return failure.empty(); }
};
AbsolutePose EstimateAbsolutePose(const ImageRegistrationOptions& options, const Camera& camera,
                                  const std::vector<Eigen::Vector2d>& xy,
                                  const std::vector<Eigen::Vector3d>& xyz);

// Why a newly registered image's pose is not to be trusted; empty when it
// is. Called with the image in the model, its new observations linked.
using RegistrationCheck =
    std::function<std::string(const UnregisteredImage&, const Reconstruction&)>;

// pairs: matches in original pixels between any images (pairs without a
// candidate, or without a registered partner, are ignored). An image that
// fails `check` (when given) is taken out again and not retried.
ImageRegistrationSummary RegisterImages(const ImageRegistrationOptions& options,
                                        const std::vector<UnregisteredImage>& images,
                                        const std::vector<ImagePairCoordinateMatches>& pairs,
                                        Reconstruction* reconstruction,
                                        const RegistrationCheck& check = {});

}  // namespace densesfm
