#include "densesfm/sfm/triangulation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <set>

#include <Eigen/Cholesky>
#include <Eigen/SVD>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

struct View {
  const TrackObservation* observation;
  const Camera* camera;
  Rigid3d cam_from_world;
  Eigen::Vector3d centre;
  Eigen::Vector2d normalized;
};

// Pixel error of X in one view; +inf when X is not in front of the camera.
double ViewError(const View& view, const Eigen::Vector3d& xyz) {
  Eigen::Vector2d projected;
  if (!view.camera->ProjectPoint(view.cam_from_world * xyz, &projected)) {
    return std::numeric_limits<double>::infinity();
  }
  return (projected - view.observation->xy).norm();
}

double RayAngle(const View& a, const View& b, const Eigen::Vector3d& xyz) {
  const Eigen::Vector3d ra = (xyz - a.centre).normalized();
  const Eigen::Vector3d rb = (xyz - b.centre).normalized();
  return std::acos(std::clamp(ra.dot(rb), -1.0, 1.0));
}

double MaxRayAngle(const std::vector<View>& views, const std::vector<size_t>& idxs,
                   const Eigen::Vector3d& xyz) {
  double best = 0.0;
  for (size_t i = 0; i < idxs.size(); ++i) {
    for (size_t j = i + 1; j < idxs.size(); ++j) {
      best = std::max(best, RayAngle(views[idxs[i]], views[idxs[j]], xyz));
    }
  }
  return best;
}

bool TriangulateViews(const std::vector<View>& views, const std::vector<size_t>& idxs,
                      Eigen::Vector3d* xyz) {
  std::vector<Rigid3d> poses;
  std::vector<Eigen::Vector2d> normalized;
  for (const size_t i : idxs) {
    poses.push_back(views[i].cam_from_world);
    normalized.push_back(views[i].normalized);
  }
  return TriangulateDlt(poses, normalized, xyz);
}

// Levenberg-Marquardt on the pixel reprojection error of the given views.
void Refine(const std::vector<View>& views, const std::vector<size_t>& idxs, Eigen::Vector3d* xyz) {
  const auto cost = [&](const Eigen::Vector3d& x) {
    double sum = 0.0;
    for (const size_t i : idxs) {
      const double e = ViewError(views[i], x);
      sum += e * e;
    }
    return sum;
  };
  double current = cost(*xyz);
  double lambda = 1e-4;
  for (int iter = 0; iter < 20 && std::isfinite(current) && current > 0.0; ++iter) {
    Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    for (const size_t i : idxs) {
      const View& view = views[i];
      const Eigen::Vector3d p = view.cam_from_world * *xyz;
      const Eigen::Vector2d uv = p.hnormalized();
      Eigen::Matrix2d d_uv;
      view.camera->ImgFromCamJacobian(uv, &d_uv, nullptr);
      Eigen::Matrix<double, 2, 3> d_p;
      d_p << 1.0 / p.z(), 0.0, -p.x() / (p.z() * p.z()), 0.0, 1.0 / p.z(), -p.y() / (p.z() * p.z());
      const Eigen::Matrix<double, 2, 3> jac =
          d_uv * d_p * view.cam_from_world.rotation.toRotationMatrix();
      const Eigen::Vector2d residual = view.camera->ImgFromCam(uv) - view.observation->xy;
      h += jac.transpose() * jac;
      g += jac.transpose() * residual;
    }
    bool improved = false;
    while (lambda < 1e8) {
      Eigen::Matrix3d damped = h;
      damped.diagonal() *= 1.0 + lambda;
      const Eigen::Vector3d step = -damped.ldlt().solve(g);
      const Eigen::Vector3d candidate = *xyz + step;
      const double candidate_cost = step.allFinite() ? cost(candidate) : current;
      if (candidate_cost < current) {
        *xyz = candidate;
        const bool converged = step.norm() < 1e-12 * std::max(1.0, xyz->norm());
        current = candidate_cost;
        lambda = std::max(1e-8, lambda * 0.1);
        improved = !converged;
        break;
      }
      lambda *= 10.0;
    }
    if (!improved) break;
  }
}

struct Candidate {
  Eigen::Vector3d xyz;
  std::vector<size_t> inliers;
  double error_sum = 0.0;
};

// Views within max_error of xyz (and in front of their camera).
Candidate Evaluate(const std::vector<View>& views, const Eigen::Vector3d& xyz, double max_error) {
  Candidate c;
  c.xyz = xyz;
  for (size_t k = 0; k < views.size(); ++k) {
    const double e = ViewError(views[k], xyz);
    if (e <= max_error) {
      c.inliers.push_back(k);
      c.error_sum += e;
    }
  }
  return c;
}

bool Better(const Candidate& a, const Candidate& b) {
  if (a.inliers.size() != b.inliers.size()) return a.inliers.size() > b.inliers.size();
  return a.error_sum < b.error_sum;
}

}  // namespace

void TriangulationOptions::Check() const {
  DENSESFM_CHECK_OPTION("triangulation", max_reproj_error > 0.0);
  DENSESFM_CHECK_OPTION("triangulation", min_tri_angle_deg >= 0.0 && min_tri_angle_deg < 180.0);
  DENSESFM_CHECK_OPTION("triangulation", min_track_length >= 2);
  DENSESFM_CHECK_OPTION("triangulation", max_exhaustive_track_length >= 2);
  DENSESFM_CHECK_OPTION("triangulation", num_sampled_pairs >= 1);
}

bool TriangulateDlt(const std::vector<Rigid3d>& cams_from_world,
                    const std::vector<Eigen::Vector2d>& normalized, Eigen::Vector3d* xyz) {
  if (cams_from_world.size() != normalized.size() || normalized.size() < 2) return false;
  Eigen::MatrixXd a(2 * normalized.size(), 4);
  for (size_t i = 0; i < normalized.size(); ++i) {
    const Matrix3x4d p = cams_from_world[i].ToMatrix();
    a.row(2 * i) = normalized[i].x() * p.row(2) - p.row(0);
    a.row(2 * i + 1) = normalized[i].y() * p.row(2) - p.row(1);
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(a, Eigen::ComputeFullV);
  const Eigen::Vector4d h = svd.matrixV().col(3);
  if (!(std::abs(h[3]) > 1e-12 * h.head<3>().norm())) return false;
  *xyz = h.head<3>() / h[3];
  return xyz->allFinite();
}

TriangulationSummary TriangulateTracks(const TriangulationOptions& options,
                                       const std::vector<Track>& tracks, Reconstruction* rec,
                                       const PointColorFn& color) {
  options.Check();
  TriangulationSummary summary;
  summary.num_tracks = tracks.size();
  const double min_angle = options.min_tri_angle_deg * M_PI / 180.0;
  const size_t min_length = static_cast<size_t>(options.min_track_length);

  std::vector<View> views;
  std::vector<std::pair<size_t, size_t>> pairs;
  for (size_t t = 0; t < tracks.size(); ++t) {
    views.clear();
    std::set<image_t> seen;
    for (const TrackObservation& obs : tracks[t]) {
      if (!seen.insert(obs.image_id).second) {
        ThrowError("triangulation: track {} has two observations in image {}", t, obs.image_id);
      }
      if (!obs.xy.allFinite()) {
        ThrowError("triangulation: track {} has a non-finite observation in image {}", t,
                   obs.image_id);
      }
      const Image* image = rec->Images().find(obs.image_id);
      if (image == nullptr) {
        ++summary.num_skipped_observations;
        continue;
      }
      const Camera& camera = rec->CameraOf(*image);
      views.push_back({&obs, &camera, image->cam_from_world, image->ProjectionCenter(),
                       camera.CamFromImg(obs.xy)});
    }
    if (views.size() < min_length) {
      ++summary.num_rejected_short;
      continue;
    }

    // Initial estimates from view pairs; the pair whose point explains the
    // most views wins, which rejects wrong observations in long tracks.
    pairs.clear();
    const size_t n = views.size();
    if (n <= static_cast<size_t>(options.max_exhaustive_track_length)) {
      for (size_t i = 0; i < n; ++i) {
        for (size_t j = i + 1; j < n; ++j) pairs.emplace_back(i, j);
      }
    } else {
      std::mt19937_64 rng(t);
      std::uniform_int_distribution<size_t> pick(0, n - 1);
      while (pairs.size() < static_cast<size_t>(options.num_sampled_pairs)) {
        const size_t i = pick(rng), j = pick(rng);
        if (i != j) pairs.emplace_back(i, j);
      }
    }
    bool any_in_front = false, any_wide = false;
    Candidate best;
    for (const auto& [i, j] : pairs) {
      Eigen::Vector3d xyz;
      if (!TriangulateViews(views, {i, j}, &xyz)) continue;
      if (!(std::isfinite(ViewError(views[i], xyz)) && std::isfinite(ViewError(views[j], xyz)))) {
        continue;
      }
      any_in_front = true;
      if (RayAngle(views[i], views[j], xyz) < min_angle) continue;
      any_wide = true;
      Candidate c = Evaluate(views, xyz, options.max_reproj_error);
      if (Better(c, best)) best = std::move(c);
    }
    if (!any_in_front) {
      ++summary.num_rejected_cheirality;
      continue;
    }
    if (!any_wide) {
      ++summary.num_rejected_angle;
      continue;
    }
    if (best.inliers.size() < min_length) {
      ++summary.num_rejected_error;
      continue;
    }

    // Re-estimate from all inliers, refine, and re-gate all views until the
    // inlier set is stable.
    for (int round = 0; round < 3; ++round) {
      Eigen::Vector3d xyz = best.xyz;
      if (best.inliers.size() > 2) TriangulateViews(views, best.inliers, &xyz);
      if (options.refine) Refine(views, best.inliers, &xyz);
      Candidate c = Evaluate(views, xyz, options.max_reproj_error);
      const bool same = c.inliers == best.inliers;
      if (c.inliers.size() >= best.inliers.size()) best = std::move(c);
      if (same) break;
    }
    if (best.inliers.size() < min_length) {
      ++summary.num_rejected_error;
      continue;
    }
    if (MaxRayAngle(views, best.inliers, best.xyz) < min_angle) {
      ++summary.num_rejected_angle;
      continue;
    }

    std::vector<TrackElement> track;
    for (const size_t k : best.inliers) {
      const TrackObservation& obs = *views[k].observation;
      Image& image = rec->GetImage(obs.image_id);
      Point2D p2;
      p2.xy = obs.xy;
      image.points2D.push_back(p2);
      track.push_back({obs.image_id, static_cast<point2D_t>(image.points2D.size() - 1)});
    }
    const TrackObservation& first = *views[best.inliers[0]].observation;
    const Vector3ub rgb = color ? color(first.image_id, first.xy) : Vector3ub::Zero();
    const point3D_t id = rec->AddPoint3D(best.xyz, std::move(track), rgb);
    rec->GetPoint3D(id).error = best.error_sum / static_cast<double>(best.inliers.size());
    ++summary.num_points;
    summary.num_observations += best.inliers.size();
    summary.num_outlier_observations += views.size() - best.inliers.size();
  }
  return summary;
}

}  // namespace densesfm
