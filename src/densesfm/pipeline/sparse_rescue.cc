#include "densesfm/pipeline/sparse_rescue.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <optional>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "densesfm/matching/sparse_geometry.h"
#include "densesfm/pipeline/image_features.h"
#include "densesfm/pipeline/photometric_check.h"
#include "densesfm/pipeline/reregistration.h"
#include "densesfm/sfm/depth_lifter.h"
#include "densesfm/sfm/image_registration.h"
#include "densesfm/sfm/triangulation.h"
#include "densesfm/util/error.h"
#include "densesfm/util/threads.h"

namespace densesfm {
namespace {

// A SIFT match of the new image lifted through one registered image.
struct Lifted {
  size_t keypoint = 0;  // In the new image.
  image_t partner = kInvalidImageId;
  Eigen::Vector2d partner_xy;
  Eigen::Vector3d xyz;
};

Vector3ub ColourAt(const ImageFeatures& features, const Eigen::Vector2d& xy) {
  const int x = std::clamp(static_cast<int>(xy.x() / features.scale), 0, features.pixels.cols - 1);
  const int y = std::clamp(static_cast<int>(xy.y() / features.scale), 0, features.pixels.rows - 1);
  const cv::Vec3b bgr = features.pixels.at<cv::Vec3b>(y, x);
  return {bgr[2], bgr[1], bgr[0]};
}

// Adds the image with one point per inlier keypoint (tracks through every
// partner it was an inlier with); returns the number of points.
size_t AddRescuedImage(const UnregisteredImage& candidate, const Rigid3d& cam_from_world,
                       const ImageFeatures& features, const std::vector<Lifted>& lifted,
                       const std::vector<size_t>& inliers, Reconstruction* model) {
  std::map<size_t, std::vector<const Lifted*>> by_keypoint;
  for (const size_t i : inliers) by_keypoint[lifted[i].keypoint].push_back(&lifted[i]);
  Image image;
  image.image_id = candidate.image_id;
  image.name = candidate.name;
  image.camera_id = candidate.camera_id;
  image.cam_from_world = cam_from_world;
  for (const auto& [keypoint, links] : by_keypoint) {
    Point2D p;
    p.xy = features.xy[keypoint];
    image.points2D.push_back(p);
  }
  model->AddImage(std::move(image));
  const Camera& camera = model->GetCamera(candidate.camera_id);
  point2D_t index = 0;
  size_t added = 0;
  for (const auto& [keypoint, links] : by_keypoint) {
    std::vector<TrackElement> track = {{candidate.image_id, index++}};
    std::vector<Rigid3d> poses = {cam_from_world};
    std::vector<Eigen::Vector2d> normalised = {camera.CamFromImg(features.xy[keypoint])};
    for (const Lifted* link : links) {
      Image& partner = model->GetImage(link->partner);
      Point2D p;
      p.xy = link->partner_xy;
      partner.points2D.push_back(p);
      track.push_back({link->partner, static_cast<point2D_t>(partner.points2D.size() - 1)});
      poses.push_back(partner.cam_from_world);
      normalised.push_back(model->CameraOf(partner).CamFromImg(link->partner_xy));
    }
    Eigen::Vector3d xyz;
    if (!TriangulateDlt(poses, normalised, &xyz)) xyz = links.front()->xyz;
    model->AddPoint3D(xyz, std::move(track), ColourAt(features, features.xy[keypoint]));
    ++added;
  }
  return added;
}

}  // namespace

void SparseRescueOptions::Check() const {
  DENSESFM_CHECK_OPTION("sparse rescue", lifting.Valid());
  DENSESFM_CHECK_OPTION("sparse rescue", max_error_px > 0.0);
  DENSESFM_CHECK_OPTION("sparse rescue", max_observation_error_px > 0.0);
  DENSESFM_CHECK_OPTION("sparse rescue", min_num_inliers >= 4);
  DENSESFM_CHECK_OPTION("sparse rescue", min_inlier_ratio >= 0.0 && min_inlier_ratio <= 1.0);
  DENSESFM_CHECK_OPTION("sparse rescue", min_photometric_inliers >= 4);
  DENSESFM_CHECK_OPTION("sparse rescue",
                        min_photometric_inlier_ratio >= 0.0 && min_photometric_inlier_ratio <= 1.0);
  DENSESFM_CHECK_OPTION("sparse rescue", min_photometric_correlation <= 1.0);
  DENSESFM_CHECK_OPTION("sparse rescue", min_photometric_contrast <= 2.0);
  DENSESFM_CHECK_OPTION("sparse rescue", ransac_iterations > 0);
}

std::string SparseRescueSummary::Report() const {
  std::string text = fmt::format(
      "sparse rescue: {} of {} unregistered images registered, {} points "
      "added, {:.1f} s",
      registered.size(), num_candidates, num_points_added, seconds);
  for (const std::string& r : registered) text += "; " + r;
  for (const std::string& f : failed) text += "; " + f;
  return text;
}

SparseRescueSummary RescueUnregisteredImages(const SparseRescueOptions& options,
                                             const MatchingOptions& matching,
                                             const std::filesystem::path& image_dir,
                                             const std::vector<ListedImage>& images,
                                             Reconstruction* model) {
  options.Check();
  if (model == nullptr) ThrowError("sparse rescue: no model given");
  const auto start = std::chrono::steady_clock::now();
  SparseRescueSummary summary;
  const std::vector<UnregisteredImage> missing = ListMissingImages(images, *model);
  summary.num_candidates = missing.size();
  if (missing.empty()) return summary;

  std::vector<image_t> registered_ids;
  for (const auto& [id, image] : model->Images()) {
    if (image.NumPoints3D() > 0) registered_ids.push_back(id);
  }
  // Features of every image involved, two threads over images.
  std::vector<std::string> names;
  for (const image_t id : registered_ids) names.push_back(model->GetImage(id).name);
  for (const UnregisteredImage& candidate : missing) names.push_back(candidate.name);
  std::vector<std::optional<ImageFeatures>> features(names.size());
#pragma omp parallel for schedule(dynamic, 1) num_threads(ResolveThreadCount(matching.num_threads))
  for (size_t k = 0; k < names.size(); ++k) {
    features[k] = LoadImageFeatures(image_dir, names[k], matching, k >= registered_ids.size());
  }

  for (size_t m = 0; m < missing.size(); ++m) {
    const UnregisteredImage& candidate = missing[m];
    const std::optional<ImageFeatures>& mine = features[registered_ids.size() + m];
    const Camera* camera = model->Cameras().find(candidate.camera_id);
    if (camera == nullptr || !mine) {
      summary.failed.push_back(candidate.name + (mine
                                                     ? ": its camera has no intrinsics in the model"
                                                     : ": cannot read the image"));
      continue;
    }
    std::vector<Lifted> lifted;
    for (size_t r = 0; r < registered_ids.size(); ++r) {
      if (!features[r]) continue;
      const Image& partner = model->GetImage(registered_ids[r]);
      const DepthLifter lifter(*model, partner, options.lifting);
      for (const auto& [i, j] :
           MatchSiftFeatures(mine->sift, features[r]->sift, matching.sift_ratio)) {
        const Eigen::Vector2d& partner_xy = features[r]->xy[static_cast<size_t>(j)];
        const std::optional<Eigen::Vector3d> xyz = lifter.Lift(partner_xy);
        if (xyz) lifted.push_back({static_cast<size_t>(i), partner.image_id, partner_xy, *xyz});
      }
    }
    ImageRegistrationOptions pnp;
    pnp.max_error_px = options.max_error_px * mine->scale;
    pnp.max_observation_error_px = options.max_observation_error_px * mine->scale;
    // The photometric check decides between the two inlier bounds.
    pnp.min_num_inliers = std::min(options.min_num_inliers, options.min_photometric_inliers);
    pnp.min_inlier_ratio = std::min(options.min_inlier_ratio, options.min_photometric_inlier_ratio);
    pnp.ransac_iterations = options.ransac_iterations;
    std::vector<Eigen::Vector2d> xy;
    std::vector<Eigen::Vector3d> xyz;
    for (const Lifted& l : lifted) {
      xy.push_back(mine->xy[l.keypoint]);
      xyz.push_back(l.xyz);
    }
    AbsolutePose pose;
    try {
      pose = EstimateAbsolutePose(pnp, *camera, xy, xyz);
    } catch (const cv::Exception& e) {
      pose.failure = std::string("OpenCV: ") + e.what();
    }
    if (pose.ok() && static_cast<int>(pose.inliers.size()) < pnp.min_num_inliers) {
      pose.failure =
          fmt::format("{} correspondences within {:.1f} px after refinement (need {})",
                      pose.inliers.size(), pnp.max_observation_error_px, pnp.min_num_inliers);
    }
    std::string photometric;
    if (pose.ok()) {
      const int n = static_cast<int>(pose.inliers.size());
      const bool enough = n >= options.min_num_inliers &&
                          n >= options.min_inlier_ratio * static_cast<double>(xy.size());
      if (!enough) {
        const PhotometricScore score = ScorePosePhotometrically(
            *model, *camera, pose.cam_from_world, mine->pixels, mine->scale);
        photometric = fmt::format(", photometric correlation {:.2f}, contrast {:.2f}",
                                  score.correlation, score.contrast);
        // NaN (too few points in view) fails both.
        if (!score.Passes(options.min_photometric_correlation, options.min_photometric_contrast)) {
          pose.failure = fmt::format(
              "{} of {} correspondences are PnP inliers (need {} and {:.0f} %, or {} with a "
              "photometric correlation >= {:.2f} and contrast >= {:.2f}: they are {:.2f} and "
              "{:.2f})",
              n, xy.size(), options.min_num_inliers, 100.0 * options.min_inlier_ratio,
              options.min_photometric_inliers, options.min_photometric_correlation,
              options.min_photometric_contrast, score.correlation, score.contrast);
        }
      }
    }
    if (!pose.ok()) {
      summary.failed.push_back(candidate.name + ": " + pose.failure);
      continue;
    }
    const size_t added =
        AddRescuedImage(candidate, pose.cam_from_world, *mine, lifted, pose.inliers, model);
    summary.num_points_added += added;
    summary.registered.push_back(fmt::format("{}: {} PnP inliers of {} lifted SIFT matches{}",
                                             candidate.name, pose.inliers.size(), lifted.size(),
                                             photometric));
  }
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

SparseRescueSummary RescueInitialModel(const SparseRescueOptions& options,
                                       const MatchingOptions& matching,
                                       const std::filesystem::path& image_dir,
                                       const std::vector<ListedImage>& images,
                                       InitialSfmResult* result) {
  InitialSfmSummary& s = result->summary;
  if (s.known_poses || s.unregistered_images.empty()) return {};
  const SparseRescueSummary rescue =
      RescueUnregisteredImages(options, matching, image_dir, images, &result->model);
  spdlog::info("{}", rescue.Report());
  const Reconstruction& model = result->model;
  std::erase_if(s.unregistered_images,
                [&](const std::string& name) { return model.FindImageWithName(name) != nullptr; });
  s.num_registered_images = model.Images().size();
  s.num_points = model.Points3D().size();
  s.num_observations = model.NumObservations();
  s.mean_track_length = model.MeanTrackLength();
  s.mean_reprojection_error = model.ComputeMeanReprojectionError();
  return rescue;
}

}  // namespace densesfm
