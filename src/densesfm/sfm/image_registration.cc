#include "densesfm/sfm/image_registration.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <set>

#include <fmt/format.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

#include "densesfm/sfm/keypoint_grid.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

// The 3D point of the nearest linked keypoint within the grid's radius.
point3D_t FindNearestPoint(const ObservedKeypointGrid& grid, const Eigen::Vector2d& xy) {
  double best = std::numeric_limits<double>::infinity();
  point3D_t found = kInvalidPoint3DId;
  grid.ForEachWithin(xy, [&](const Point2D& p, double d2) {
    if (d2 <= best) {
      best = d2;
      found = p.point3D_id;
    }
  });
  return found;
}

struct Correspondence {
  Eigen::Vector2d xy;  // In the new image, pixels.
  point3D_t point3D_id;
};

// 2D-3D correspondences of `image_id` through its matches to registered images.
std::vector<Correspondence> CollectCorrespondences(
    image_t image_id, const std::vector<ImagePairCoordinateMatches>& pairs,
    const Reconstruction& model, double radius) {
  std::map<image_t, ObservedKeypointGrid> grids;
  std::set<std::tuple<double, double, point3D_t>> seen;
  std::vector<Correspondence> out;
  for (const ImagePairCoordinateMatches& pair : pairs) {
    const bool first = pair.image_id1 == image_id;
    if (!first && pair.image_id2 != image_id) continue;
    const image_t other = first ? pair.image_id2 : pair.image_id1;
    const Image* registered = model.Images().find(other);
    if (registered == nullptr) continue;
    auto grid = grids.try_emplace(other, *registered, radius).first;
    for (const CoordinateMatch& m : pair.matches) {
      const Eigen::Vector2d& mine = first ? m.xy1 : m.xy2;
      const point3D_t id = FindNearestPoint(grid->second, first ? m.xy2 : m.xy1);
      if (id == kInvalidPoint3DId || !seen.emplace(mine.x(), mine.y(), id).second) continue;
      out.push_back({mine, id});
    }
  }
  return out;
}

double ObservationError(const Camera& camera, const Rigid3d& cam_from_world,
                        const Eigen::Vector3d& xyz, const Eigen::Vector2d& xy) {
  Eigen::Vector2d projected;
  if (!camera.ProjectPoint(cam_from_world * xyz, &projected)) {
    return std::numeric_limits<double>::infinity();
  }
  return (projected - xy).norm();
}

// Registers one image; returns why it failed ("" on success).
std::string RegisterOne(const ImageRegistrationOptions& options, const UnregisteredImage& candidate,
                        const std::vector<ImagePairCoordinateMatches>& pairs,
                        Reconstruction* reconstruction, size_t* num_added) {
  if (reconstruction->Images().contains(candidate.image_id)) {
    return fmt::format("image id {} is already in the model", candidate.image_id);
  }
  const Camera* camera = reconstruction->Cameras().find(candidate.camera_id);
  if (camera == nullptr) return "its camera has no intrinsics in the model";
  const std::vector<Correspondence> matches = CollectCorrespondences(
      candidate.image_id, pairs, *reconstruction, options.max_keypoint_distance_px);
  std::vector<Eigen::Vector2d> xy;
  std::vector<Eigen::Vector3d> xyz;
  for (const Correspondence& c : matches) {
    xy.push_back(c.xy);
    xyz.push_back(reconstruction->GetPoint3D(c.point3D_id).xyz);
  }
  const AbsolutePose estimate = EstimateAbsolutePose(options, *camera, xy, xyz);
  if (!estimate.ok()) return estimate.failure;
  const Rigid3d& cam_from_world = estimate.cam_from_world;

  // One observation per point: the keypoint that reprojects best.
  std::map<point3D_t, std::pair<double, Eigen::Vector2d>> best;
  for (const Correspondence& c : matches) {
    const double error = ObservationError(*camera, cam_from_world,
                                          reconstruction->GetPoint3D(c.point3D_id).xyz, c.xy);
    if (!(error <= options.max_observation_error_px)) continue;
    auto [it, inserted] = best.try_emplace(c.point3D_id, error, c.xy);
    if (!inserted && error < it->second.first) it->second = {error, c.xy};
  }
  // One point per keypoint: a pixel linked to two points (a split track seen
  // through two partners) keeps the one it reprojects onto best.
  std::map<std::pair<double, double>, std::pair<double, point3D_t>> by_pixel;
  for (const auto& [point_id, entry] : best) {
    const auto key = std::make_pair(entry.second.x(), entry.second.y());
    auto [it, inserted] = by_pixel.try_emplace(key, entry.first, point_id);
    if (!inserted && entry.first < it->second.first) it->second = {entry.first, point_id};
  }
  if (static_cast<int>(by_pixel.size()) < options.min_num_inliers) {
    return fmt::format("{} observations within {} px after pose refinement (need {})",
                       by_pixel.size(), options.max_observation_error_px, options.min_num_inliers);
  }
  Image image;
  image.image_id = candidate.image_id;
  image.name = candidate.name;
  image.camera_id = candidate.camera_id;
  image.cam_from_world = cam_from_world;
  for (const auto& [xy, entry] : by_pixel) {
    Point2D p;
    p.xy = Eigen::Vector2d(xy.first, xy.second);
    image.points2D.push_back(p);
  }
  reconstruction->AddImage(std::move(image));
  point2D_t idx = 0;
  for (const auto& [xy, entry] : by_pixel) {
    reconstruction->AddObservation(entry.second, {candidate.image_id, idx++});
  }
  *num_added = by_pixel.size();
  return {};
}

}  // namespace

AbsolutePose EstimateAbsolutePose(const ImageRegistrationOptions& options, const Camera& camera,
                                  const std::vector<Eigen::Vector2d>& xy,
                                  const std::vector<Eigen::Vector3d>& xyz) {
  AbsolutePose result;
  if (xy.size() != xyz.size())
    ThrowError("absolute pose: {} pixels but {} points", xy.size(), xyz.size());
  if (static_cast<int>(xy.size()) < options.min_num_inliers) {
    result.failure =
        fmt::format("{} 2D-3D correspondences (need {})", xy.size(), options.min_num_inliers);
    return result;
  }
  // PnP on normalised (undistorted) coordinates with K = I.
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> normalised;
  for (size_t i = 0; i < xy.size(); ++i) {
    const Eigen::Vector2d n = camera.CamFromImg(xy[i]);
    object.emplace_back(xyz[i].x(), xyz[i].y(), xyz[i].z());
    normalised.emplace_back(n.x(), n.y());
  }
  const double threshold = options.max_error_px / camera.MeanFocalLength();
  cv::Mat rvec, tvec;
  std::vector<int> ransac_inliers;
  const bool found =
      cv::solvePnPRansac(object, normalised, cv::Mat::eye(3, 3, CV_64F), cv::noArray(), rvec, tvec,
                         false, options.ransac_iterations, static_cast<float>(threshold),
                         options.ransac_confidence, ransac_inliers, cv::SOLVEPNP_AP3P);
  result.num_ransac_inliers = ransac_inliers.size();
  const double ratio = static_cast<double>(ransac_inliers.size()) / static_cast<double>(xy.size());
  if (!found || static_cast<int>(ransac_inliers.size()) < options.min_num_inliers ||
      ratio < options.min_inlier_ratio) {
    result.failure = fmt::format("{} of {} correspondences are PnP inliers (need {} and {:.0f} %)",
                                 ransac_inliers.size(), xy.size(), options.min_num_inliers,
                                 100.0 * options.min_inlier_ratio);
    return result;
  }
  auto refine = [&](const std::vector<int>& subset) {
    std::vector<cv::Point3d> object_in;
    std::vector<cv::Point2d> normalised_in;
    for (const int i : subset) {
      object_in.push_back(object[static_cast<size_t>(i)]);
      normalised_in.push_back(normalised[static_cast<size_t>(i)]);
    }
    cv::solvePnPRefineLM(object_in, normalised_in, cv::Mat::eye(3, 3, CV_64F), cv::noArray(), rvec,
                         tvec);
  };
  auto pose = [&] {
    cv::Mat rotation_cv;
    cv::Rodrigues(rvec, rotation_cv);
    Eigen::Matrix3d rotation;
    Eigen::Vector3d translation;
    cv::cv2eigen(rotation_cv, rotation);
    cv::cv2eigen(tvec, translation);
    return Rigid3d(Eigen::Quaterniond(rotation).normalized(), translation);
  };
  auto close_to = [&](const Rigid3d& cam_from_world) {
    std::vector<int> close;
    for (size_t i = 0; i < xy.size(); ++i) {
      if (ObservationError(camera, cam_from_world, xyz[i], xy[i]) <=
          options.max_observation_error_px) {
        close.push_back(static_cast<int>(i));
      }
    }
    return close;
  };
  // Refine on the RANSAC inliers, then once more on the correspondences
  // within the observation threshold of that pose.
  refine(ransac_inliers);
  const std::vector<int> close = close_to(pose());
  if (static_cast<int>(close.size()) >= options.min_num_inliers) refine(close);
  result.cam_from_world = pose();
  for (const int i : close_to(result.cam_from_world))
    result.inliers.push_back(static_cast<size_t>(i));
  return result;
}

void ImageRegistrationOptions::Check() const {
  DENSESFM_CHECK_OPTION("image registration", max_error_px > 0);
  DENSESFM_CHECK_OPTION("image registration", min_num_inliers >= 4);
  DENSESFM_CHECK_OPTION("image registration", min_inlier_ratio >= 0 && min_inlier_ratio <= 1);
  DENSESFM_CHECK_OPTION("image registration", max_keypoint_distance_px > 0);
  DENSESFM_CHECK_OPTION("image registration", max_observation_error_px > 0);
  DENSESFM_CHECK_OPTION("image registration", ransac_iterations > 0);
  DENSESFM_CHECK_OPTION("image registration", ransac_confidence > 0 && ransac_confidence < 1);
}

std::string ImageRegistrationSummary::Report() const {
  std::string text =
      fmt::format("re-registration: {} of {} images registered, {} observations added",
                  registered.size(), num_candidates, num_observations_added);
  for (const std::string& f : failed) text += "; " + f;
  return text;
}

ImageRegistrationSummary RegisterImages(const ImageRegistrationOptions& options,
                                        const std::vector<UnregisteredImage>& images,
                                        const std::vector<ImagePairCoordinateMatches>& pairs,
                                        Reconstruction* reconstruction,
                                        const RegistrationCheck& check) {
  options.Check();
  ImageRegistrationSummary summary;
  summary.num_candidates = images.size();
  // Passes until nothing more registers: a later image can link through an
  // earlier one's new observations.
  std::vector<UnregisteredImage> pending = images;
  std::vector<std::string> reasons, rejected;
  for (bool progress = true; progress && !pending.empty();) {
    progress = false;
    std::vector<UnregisteredImage> still;
    reasons.clear();
    for (const UnregisteredImage& candidate : pending) {
      size_t added = 0;
      std::string reason;
      try {
        reason = RegisterOne(options, candidate, pairs, reconstruction, &added);
      } catch (const cv::Exception& e) {
        reason = std::string("OpenCV: ") + e.what();
      }
      if (reason.empty() && check) {
        const std::string doubt = check(candidate, *reconstruction);
        if (!doubt.empty()) {
          reconstruction->DeleteImage(candidate.image_id);
          rejected.push_back(candidate.name + ": " + doubt);
          continue;
        }
      }
      if (reason.empty()) {
        summary.registered.push_back(candidate.name);
        summary.num_observations_added += added;
        progress = true;
      } else {
        still.push_back(candidate);
        reasons.push_back(candidate.name + ": " + reason);
      }
    }
    pending = std::move(still);
  }
  summary.failed = std::move(rejected);
  summary.failed.insert(summary.failed.end(), reasons.begin(), reasons.end());
  return summary;
}

}  // namespace densesfm
