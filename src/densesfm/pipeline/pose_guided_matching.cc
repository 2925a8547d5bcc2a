#include "densesfm/pipeline/pose_guided_matching.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <numbers>
#include <tuple>

#include <Eigen/Dense>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "densesfm/matching/match_images.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

// A registered image as the overlap test sees it.
struct PosedView {
  const Image* image = nullptr;
  const Camera* camera = nullptr;
  Eigen::Matrix3d K, R;  // Pinhole calibration; rotation cam_from_world.
  Eigen::Vector3d t, centre;
  double width = 0, height = 0;
  std::vector<std::pair<point3D_t, Eigen::Vector3d>> samples;  // Evenly strided.
};

std::vector<PosedView> PosedViews(const Reconstruction& model, int max_points) {
  std::vector<PosedView> views;
  for (const auto& [image_id, image] : model.Images()) {
    const Camera& camera = model.CameraOf(image);
    PosedView view;
    view.image = &image;
    view.camera = &camera;
    view.K = camera.CalibrationMatrix();
    view.R = image.cam_from_world.rotation.toRotationMatrix();
    view.t = image.cam_from_world.translation;
    view.centre = image.ProjectionCenter();
    view.width = static_cast<double>(camera.width);
    view.height = static_cast<double>(camera.height);
    std::vector<point3D_t> ids;
    for (const Point2D& p : image.points2D) {
      if (p.HasPoint3D()) ids.push_back(p.point3D_id);
    }
    const size_t stride = std::max<size_t>(1, (ids.size() + max_points - 1) / max_points);
    for (size_t k = 0; k < ids.size(); k += stride) {
      view.samples.emplace_back(ids[k], model.GetPoint3D(ids[k]).xyz);
    }
    views.push_back(std::move(view));
  }
  return views;
}

// Pinhole projection of a world point; false behind the camera or outside
// the image.
bool ProjectInside(const PosedView& view, const Eigen::Vector3d& xyz, Eigen::Vector2d* xy) {
  const Eigen::Vector3d cam = view.R * xyz + view.t;
  if (!(cam.z() > 0)) return false;
  const Eigen::Vector3d h = view.K * cam;
  *xy = h.head<2>() / h.z();
  return xy->x() >= 0 && xy->y() >= 0 && xy->x() < view.width && xy->y() < view.height;
}

// Fills `pair` with the overlap and the seed correspondences; false when the
// views do not overlap enough.
bool OverlapOf(const PoseGuidedMatchingOptions& options, const PosedView& a, const PosedView& b,
               PoseGuidedPair* pair) {
  const double min_cos = std::cos(options.max_ray_angle_deg * std::numbers::pi / 180.0);
  std::vector<std::pair<point3D_t, std::pair<Eigen::Vector2d, Eigen::Vector2d>>> shared;
  const auto count_shared = [&](const PosedView& view) {
    size_t count = 0;
    for (const auto& [id, xyz] : view.samples) {
      Eigen::Vector2d xa, xb;
      if (!ProjectInside(a, xyz, &xa) || !ProjectInside(b, xyz, &xb)) continue;
      const Eigen::Vector3d ra = (a.centre - xyz).normalized(), rb = (b.centre - xyz).normalized();
      if (ra.dot(rb) < min_cos) continue;
      ++count;
      shared.push_back({id, {xa, xb}});
    }
    return view.samples.empty() ? 0.0 : static_cast<double>(count) / view.samples.size();
  };
  const double share = std::min(count_shared(a), count_shared(b));
  std::sort(shared.begin(), shared.end(),
            [](const auto& x, const auto& y) { return x.first < y.first; });
  shared.erase(std::unique(shared.begin(), shared.end(),
                           [](const auto& x, const auto& y) { return x.first == y.first; }),
               shared.end());
  if (share < options.min_shared_fraction ||
      static_cast<int>(shared.size()) < options.min_shared_points) {
    return false;
  }
  pair->name_a = a.image->name;
  pair->name_b = b.image->name;
  pair->shared_fraction = share;
  pair->geometry.F = FundamentalMatrix(*a.camera, *a.image, *b.camera, *b.image);
  for (const auto& [id, xy] : shared) {
    pair->geometry.points_a.push_back(xy.first);
    pair->geometry.points_b.push_back(xy.second);
  }
  return true;
}

// The candidates, most overlapping first, that keep both images under
// `max_partners` matched partners; sorted by names again.
std::vector<PoseGuidedPair> WithinPartnerLimit(
    int max_partners, const std::set<std::pair<std::string, std::string>>& matched,
    std::vector<PoseGuidedPair> candidates) {
  if (max_partners <= 0) return candidates;
  std::map<std::string, int> partners;
  for (const auto& [a, b] : matched) ++partners[a], ++partners[b];
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const PoseGuidedPair& x, const PoseGuidedPair& y) {
                     return x.shared_fraction > y.shared_fraction;
                   });
  std::vector<PoseGuidedPair> kept;
  for (PoseGuidedPair& pair : candidates) {
    int& partners_a = partners[pair.name_a];
    int& partners_b = partners[pair.name_b];
    if (partners_a >= max_partners || partners_b >= max_partners) continue;
    ++partners_a, ++partners_b;
    kept.push_back(std::move(pair));
  }
  std::sort(kept.begin(), kept.end(), [](const PoseGuidedPair& x, const PoseGuidedPair& y) {
    return std::tie(x.name_a, x.name_b) < std::tie(y.name_a, y.name_b);
  });
  return kept;
}

}  // namespace


void PoseGuidedMatchingOptions::Check() const {
  DENSESFM_CHECK_OPTION("pose_guided_matching",
                        min_shared_fraction >= 0 && min_shared_fraction <= 1);
  DENSESFM_CHECK_OPTION("pose_guided_matching", min_shared_points >= 8);
  DENSESFM_CHECK_OPTION("pose_guided_matching", max_ray_angle_deg > 0 && max_ray_angle_deg <= 180);
  DENSESFM_CHECK_OPTION("pose_guided_matching", max_points_per_image > 0);
  DENSESFM_CHECK_OPTION("pose_guided_matching", max_partners_per_image >= 0);
  DENSESFM_CHECK_OPTION("pose_guided_matching", ba_rounds >= 0);
}

std::string PoseGuidedSummary::Report() const {
  if (!skipped.empty()) return fmt::format("pose-guided matching: skipped ({})", skipped);
  return fmt::format(
      "pose-guided matching: {} of {} overlapping pairs without matches verified, {} matches, "
      "{:.1f} s",
      num_matched, num_candidates, num_matches, seconds);
}

std::vector<PoseGuidedPair> SelectPoseGuidedPairs(
    const PoseGuidedMatchingOptions& options, const Reconstruction& model,
    const std::set<std::pair<std::string, std::string>>& matched) {
  options.Check();
  std::vector<PosedView> views = PosedViews(model, options.max_points_per_image);
  std::sort(views.begin(), views.end(),
            [](const PosedView& x, const PosedView& y) { return x.image->name < y.image->name; });
  std::vector<std::pair<int, int>> todo;
  for (int i = 0; i < static_cast<int>(views.size()); ++i) {
    for (int j = i + 1; j < static_cast<int>(views.size()); ++j) {
      const std::string &a = views[i].image->name, &b = views[j].image->name;
      if (!matched.count({a, b}) && !matched.count({b, a})) todo.emplace_back(i, j);
    }
  }
  std::vector<PoseGuidedPair> found(todo.size());
  std::vector<char> ok(todo.size(), 0);
#pragma omp parallel for schedule(dynamic, 16)
  for (size_t k = 0; k < todo.size(); ++k) {
    ok[k] = OverlapOf(options, views[todo[k].first], views[todo[k].second], &found[k]);
  }
  std::vector<PoseGuidedPair> pairs;
  for (size_t k = 0; k < todo.size(); ++k) {
    if (ok[k]) pairs.push_back(std::move(found[k]));
  }
  return WithinPartnerLimit(options.max_partners_per_image, matched, std::move(pairs));
}

PoseGuidedSummary MatchPoseGuidedPairs(const PoseGuidedMatchingOptions& options,
                                       const MatchingOptions& matching,
                                       const InitialSfmOptions& sfm_options,
                                       const std::filesystem::path& image_dir,
                                       const std::vector<PairMatches>& matches,
                                       const std::filesystem::path& work_dir,
                                       InitialSfmResult* result) {
  const auto start = std::chrono::steady_clock::now();
  PoseGuidedSummary summary;
  if (ParseMatcherName(matching.matcher).kind != MatcherName::Kind::kEpiPM) {
    summary.skipped = "it needs the EpiPM matcher";
    return summary;
  }
  std::set<std::pair<std::string, std::string>> matched;
  for (const PairMatches& pair : matches) {
    if (pair.ok() && !pair.matches.empty()) matched.insert({pair.name_a, pair.name_b});
  }
  const std::vector<PoseGuidedPair> pairs = SelectPoseGuidedPairs(options, result->model, matched);
  summary.num_candidates = pairs.size();
  if (!pairs.empty()) {
    auto known = std::make_shared<KnownPairGeometries>();
    std::vector<ImagePair> list;
    std::set<std::string> names;
    for (const PoseGuidedPair& pair : pairs) {
      (*known)[{pair.name_a, pair.name_b}] = pair.geometry;
      list.emplace_back(pair.name_a, pair.name_b);
      names.insert(pair.name_a);
      names.insert(pair.name_b);
    }
    const MatchStore store(work_dir / "pose-guided-matches");
    MatchImages(image_dir, {names.begin(), names.end()}, list, matching, store, known);
    std::vector<PairMatches> all = matches;
    all.insert(all.end(), result->merge_links.begin(), result->merge_links.end());
    for (PairMatches& pair : ReadStoredMatches(store)) {
      ++summary.num_matched;
      summary.num_matches += pair.matches.size();
      all.push_back(std::move(pair));
    }
    if (summary.num_matched > 0) {
      InitialSfmOptions retriangulation = sfm_options;
      if (options.ba_rounds > 0) retriangulation.ba_rounds = options.ba_rounds;
      RetriangulateInitialModel(retriangulation, image_dir, all, result);
      result->summary.num_pairs += summary.num_matched;
      result->summary.num_matches += summary.num_matches;
    }
  }
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace densesfm
