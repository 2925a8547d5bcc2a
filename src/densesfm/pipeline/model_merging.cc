#include "densesfm/pipeline/model_merging.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <memory>
#include <optional>
#include <random>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "densesfm/matching/retrieval.h"
#include "densesfm/matching/sparse_geometry.h"
#include "densesfm/pipeline/image_features.h"
#include "densesfm/sfm/depth_lifter.h"
#include "densesfm/util/error.h"
#include "densesfm/util/threads.h"

namespace densesfm {
namespace {

using FeatureMap = std::map<std::string, std::shared_ptr<const ImageFeatures>>;

// Features of the named images the map lacks (null for unreadable ones).
void LoadFeatures(const std::filesystem::path& image_dir, const std::vector<std::string>& names,
                  const MatchingOptions& matching, FeatureMap* features) {
  std::vector<std::string> todo;
  for (const std::string& name : names) {
    if (!features->contains(name)) todo.push_back(name);
  }
  std::vector<std::shared_ptr<const ImageFeatures>> loaded(todo.size());
#pragma omp parallel for schedule(dynamic, 1) num_threads(ResolveThreadCount(matching.num_threads))
  for (size_t k = 0; k < todo.size(); ++k) {
    std::optional<ImageFeatures> f = LoadImageFeatures(image_dir, todo[k], matching, false);
    if (f) loaded[k] = std::make_shared<const ImageFeatures>(std::move(*f));
  }
  for (size_t k = 0; k < todo.size(); ++k) (*features)[todo[k]] = loaded[k];
}

// The pairs (image of main, image of other) to match: every pair of an image
// only main holds with one only other holds, or a shortlist by VLAD
// similarity when there are more than options.max_pairs.
std::vector<std::pair<image_t, image_t>> CrossPairs(const ModelMergingOptions& options,
                                                    const Reconstruction& main,
                                                    const Reconstruction& other,
                                                    const FeatureMap& features) {
  std::vector<image_t> main_ids, other_ids;
  for (const auto& [id, image] : main.Images()) {
    if (!other.Images().contains(id) && features.at(image.name)) main_ids.push_back(id);
  }
  for (const auto& [id, image] : other.Images()) {
    if (!main.Images().contains(id) && features.at(image.name)) other_ids.push_back(id);
  }
  std::vector<std::pair<image_t, image_t>> pairs;
  if (main_ids.size() * other_ids.size() <= static_cast<size_t>(options.max_pairs)) {
    for (const image_t a : main_ids) {
      for (const image_t b : other_ids) pairs.emplace_back(a, b);
    }
    return pairs;
  }
  std::vector<cv::Mat> descriptors;
  for (const image_t a : main_ids) {
    descriptors.push_back(features.at(main.GetImage(a).name)->sift.descriptors);
  }
  for (const image_t b : other_ids) {
    descriptors.push_back(features.at(other.GetImage(b).name)->sift.descriptors);
  }
  const cv::Mat vocabulary = TrainVocabulary(descriptors, RetrievalOptions());
  cv::Mat main_vlad, other_vlad;
  for (size_t i = 0; i < descriptors.size(); ++i) {
    const cv::Mat v = VladDescriptor(descriptors[i], vocabulary);
    (i < main_ids.size() ? main_vlad : other_vlad).push_back(v);
  }
  const cv::Mat similarity = other_vlad * main_vlad.t();
  const int k = std::min<int>(options.max_partners, static_cast<int>(main_ids.size()));
  for (size_t j = 0; j < other_ids.size(); ++j) {
    std::vector<int> order(main_ids.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
    const float* row = similarity.ptr<float>(static_cast<int>(j));
    std::partial_sort(order.begin(), order.begin() + k, order.end(),
                      [&](int x, int y) { return row[x] > row[y]; });
    for (int i = 0; i < k; ++i) pairs.emplace_back(main_ids[order[i]], other_ids[j]);
  }
  return pairs;
}

// 3D-3D correspondences between the two models: lifted SIFT matches of the
// cross pairs, and each shared image's observations in `other` lifted at the
// same pixel in `main`.
std::vector<MergeCorrespondence> Correspondences(const ModelMergingOptions& options,
                                                 const MatchingOptions& matching,
                                                 const Reconstruction& main,
                                                 const Reconstruction& other,
                                                 const FeatureMap& features) {
  std::vector<MergeCorrespondence> result;
  for (const auto& [id, image] : other.Images()) {
    if (!main.Images().contains(id)) continue;
    const Image& in_main = main.GetImage(id);
    const DepthLifter lifter(main, in_main, options.lifting);
    for (const Point2D& p : image.points2D) {
      if (!p.HasPoint3D()) continue;
      const std::optional<Eigen::Vector3d> xyz = lifter.Lift(p.xy);
      if (xyz) result.push_back({id, id, p.xy, p.xy, *xyz, other.GetPoint3D(p.point3D_id).xyz});
    }
  }
  const std::vector<std::pair<image_t, image_t>> pairs = CrossPairs(options, main, other, features);
  std::vector<std::vector<MergeCorrespondence>> found(pairs.size());
#pragma omp parallel for schedule(dynamic, 1) num_threads(ResolveThreadCount(matching.num_threads))
  for (size_t k = 0; k < pairs.size(); ++k) {
    const Image& a = main.GetImage(pairs[k].first);
    const Image& b = other.GetImage(pairs[k].second);
    const ImageFeatures& fa = *features.at(a.name);
    const ImageFeatures& fb = *features.at(b.name);
    const DepthLifter lift_a(main, a, options.lifting);
    const DepthLifter lift_b(other, b, options.lifting);
    for (const auto& [i, j] : MatchSiftFeatures(fa.sift, fb.sift, matching.sift_ratio)) {
      const Eigen::Vector2d& xa = fa.xy[static_cast<size_t>(i)];
      const Eigen::Vector2d& xb = fb.xy[static_cast<size_t>(j)];
      const auto xyz_a = lift_a.Lift(xa);
      if (!xyz_a) continue;
      const auto xyz_b = lift_b.Lift(xb);
      if (xyz_b) found[k].push_back({a.image_id, b.image_id, xa, xb, *xyz_a, *xyz_b});
    }
  }
  for (auto& f : found) result.insert(result.end(), f.begin(), f.end());
  return result;
}

// Whether xyz (in the image's model frame) projects within max_error of xy
// at a depth within max_depth_error (relative) of the lifted point's: with
// narrow fields of view the reprojection barely sees depth.
bool Reprojects(const Reconstruction& model, image_t image_id, const Eigen::Vector3d& xyz,
                const Eigen::Vector3d& lifted, const Eigen::Vector2d& xy, double max_error,
                double max_depth_error) {
  const Image& image = model.GetImage(image_id);
  const Eigen::Vector3d in_cam = image.cam_from_world * xyz;
  const double lifted_depth = (image.cam_from_world * lifted).z();
  if (std::abs(in_cam.z() - lifted_depth) > max_depth_error * lifted_depth) return false;
  Eigen::Vector2d projected;
  if (!model.CameraOf(image).ProjectPoint(in_cam, &projected)) return false;
  return (projected - xy).squaredNorm() <= max_error * max_error;
}

struct SupportTest {
  double max_error = 0.0, max_depth_error = 0.0;
};

bool Supports(const Reconstruction& main, const Reconstruction& other, const Sim3d& main_from_other,
              const Sim3d& other_from_main, const MergeCorrespondence& c, const SupportTest& test) {
  return Reprojects(main, c.main_image, main_from_other * c.other_xyz, c.main_xyz, c.main_xy,
                    test.max_error, test.max_depth_error) &&
         Reprojects(other, c.other_image, other_from_main * c.main_xyz, c.other_xyz, c.other_xy,
                    test.max_error, test.max_depth_error);
}

std::vector<size_t> Inliers(const Reconstruction& main, const Reconstruction& other,
                            const Sim3d& main_from_other,
                            const std::vector<MergeCorrespondence>& correspondences,
                            const std::vector<size_t>& candidates, const SupportTest& test) {
  const Sim3d other_from_main = main_from_other.Inverse();
  std::vector<size_t> inliers;
  for (const size_t k : candidates) {
    if (Supports(main, other, main_from_other, other_from_main, correspondences[k], test)) {
      inliers.push_back(k);
    }
  }
  return inliers;
}

bool FitSim3(const std::vector<MergeCorrespondence>& correspondences,
             const std::vector<size_t>& subset, Sim3d* main_from_other) {
  std::vector<Eigen::Vector3d> src, dst;
  for (const size_t k : subset) {
    src.push_back(correspondences[k].other_xyz);
    dst.push_back(correspondences[k].main_xyz);
  }
  return EstimateSim3d(src, dst, main_from_other) && std::isfinite(main_from_other->scale) &&
         main_from_other->scale > 0.0;
}

// The inliers between images of different models as matches per image pair.
void AddLinks(const Reconstruction& main, const Reconstruction& other,
              const std::vector<MergeCorrespondence>& correspondences,
              const std::vector<size_t>& inliers, std::vector<PairMatches>* links) {
  std::map<std::pair<image_t, image_t>, PairMatches> by_pair;
  for (const size_t k : inliers) {
    const MergeCorrespondence& c = correspondences[k];
    if (c.main_image == c.other_image) continue;
    PairMatches& pair = by_pair[{c.main_image, c.other_image}];
    pair.name_a = main.GetImage(c.main_image).name;
    pair.name_b = other.GetImage(c.other_image).name;
    pair.matches.push_back({static_cast<float>(c.main_xy.x()), static_cast<float>(c.main_xy.y()),
                            static_cast<float>(c.other_xy.x()), static_cast<float>(c.other_xy.y()),
                            1.0f});
  }
  for (auto& [ids, pair] : by_pair) links->push_back(std::move(pair));
}

}  // namespace

void ModelMergingOptions::Check() const {
  DENSESFM_CHECK_OPTION("model merging", lifting.Valid());
  DENSESFM_CHECK_OPTION("model merging", max_error_px > 0.0);
  DENSESFM_CHECK_OPTION("model merging", max_depth_error > 0.0);
  DENSESFM_CHECK_OPTION("model merging", min_inliers >= 3);
  DENSESFM_CHECK_OPTION("model merging", min_supporting_pairs >= 1);
  DENSESFM_CHECK_OPTION("model merging", ransac_iterations > 0);
  DENSESFM_CHECK_OPTION("model merging", max_pairs >= 1);
  DENSESFM_CHECK_OPTION("model merging", max_partners >= 1);
}

std::string ModelMergingSummary::Report() const {
  std::string text =
      fmt::format("model merging: {} of {} further models merged, {} images added, {:.1f} s",
                  merged.size(), num_models, num_images_added, seconds);
  for (const std::string& m : merged) text += "; merged " + m;
  for (const std::string& f : failed) text += "; not merged " + f;
  return text;
}

MergeTransform EstimateMergeTransform(const ModelMergingOptions& options,
                                      const Reconstruction& main, const Reconstruction& other,
                                      const std::vector<MergeCorrespondence>& correspondences,
                                      double pixel_scale) {
  options.Check();
  MergeTransform result;
  const SupportTest test{options.max_error_px * pixel_scale, options.max_depth_error};
  // Hypotheses come from one image pair at a time (a pair's correct matches
  // are far denser among its own than among all), weighted by its size.
  std::map<std::pair<image_t, image_t>, std::vector<size_t>> by_pair;
  for (size_t k = 0; k < correspondences.size(); ++k) {
    by_pair[{correspondences[k].main_image, correspondences[k].other_image}].push_back(k);
  }
  std::vector<const std::vector<size_t>*> groups;
  std::vector<double> weights;
  for (const auto& [pair, members] : by_pair) {
    if (members.size() < 3) continue;
    groups.push_back(&members);
    weights.push_back(static_cast<double>(members.size()));
  }
  std::vector<size_t> all(correspondences.size());
  for (size_t k = 0; k < all.size(); ++k) all[k] = k;
  if (groups.empty()) {
    result.failure = fmt::format("{} correspondences, no image pair with three", all.size());
    return result;
  }
  std::mt19937_64 rng(0);
  std::discrete_distribution<size_t> pick_group(weights.begin(), weights.end());
  Sim3d best;
  std::vector<size_t> best_inliers;
  for (int iteration = 0; iteration < options.ransac_iterations; ++iteration) {
    const std::vector<size_t>& members = *groups[pick_group(rng)];
    std::uniform_int_distribution<size_t> pick(0, members.size() - 1);
    const size_t i = members[pick(rng)], j = members[pick(rng)], k = members[pick(rng)];
    if (i == j || j == k || i == k) continue;
    Sim3d candidate;
    if (!FitSim3(correspondences, {i, j, k}, &candidate)) continue;
    // Cheap test on the sample's own pair first.
    if (Inliers(main, other, candidate, correspondences, members, test).size() < 3) continue;
    std::vector<size_t> inliers = Inliers(main, other, candidate, correspondences, all, test);
    if (inliers.size() > best_inliers.size()) {
      best = candidate;
      best_inliers = std::move(inliers);
    }
  }
  // Least squares on the inliers, with the inlier bound tightened to a half
  // and a quarter: the 3D-3D fit weighs badly lifted points (depth edges,
  // sparse neighbours) heavily, and the tighter bounds drop them.
  for (const double factor : {1.0, 0.5, 0.25}) {
    const SupportTest tighter{factor * test.max_error, factor * test.max_depth_error};
    std::vector<size_t> fit = Inliers(main, other, best, correspondences, all, tighter);
    for (int round = 0; round < 5 && fit.size() >= 10; ++round) {
      Sim3d refined;
      if (!FitSim3(correspondences, fit, &refined)) break;
      best = refined;
      std::vector<size_t> next = Inliers(main, other, best, correspondences, all, tighter);
      if (next == fit) break;
      fit = std::move(next);
    }
  }
  if (!best_inliers.empty()) {
    best_inliers = Inliers(main, other, best, correspondences, all, test);
  }
  std::map<std::pair<image_t, image_t>, int> support;
  for (const size_t k : best_inliers) {
    ++support[{correspondences[k].main_image, correspondences[k].other_image}];
  }
  for (const auto& [pair, count] : support) result.num_supporting_pairs += count >= 3 ? 1 : 0;
  result.main_from_other = best;
  result.inliers = std::move(best_inliers);
  const int n = static_cast<int>(result.inliers.size());
  if (n < options.min_inliers || result.num_supporting_pairs < options.min_supporting_pairs) {
    result.failure = fmt::format(
        "{} of {} correspondences support the best transform over {} image pairs (need {} over "
        "{})",
        n, correspondences.size(), result.num_supporting_pairs, options.min_inliers,
        options.min_supporting_pairs);
  }
  return result;
}

void AddTransformedModel(const Reconstruction& other, const Sim3d& main_from_other,
                         Reconstruction* main) {
  for (const auto& [id, camera] : other.Cameras()) {
    if (!main->Cameras().contains(id)) main->AddCamera(camera);
  }
  for (const auto& [id, image] : other.Images()) {
    if (main->Images().contains(id)) continue;
    Image added;
    added.image_id = id;
    added.name = image.name;
    added.camera_id = image.camera_id;
    added.cam_from_world = main_from_other.TransformPose(image.cam_from_world);
    main->AddImage(std::move(added));
  }
  for (const auto& [point_id, point] : other.Points3D()) {
    AddPointFrom(other, point, main_from_other * point.xyz, main);
  }
}

ModelMergingSummary MergeModels(const ModelMergingOptions& options, const MatchingOptions& matching,
                                const std::filesystem::path& image_dir,
                                std::vector<Reconstruction> others, Reconstruction* main,
                                std::vector<PairMatches>* links) {
  options.Check();
  if (main == nullptr) ThrowError("model merging: no model given");
  const auto start = std::chrono::steady_clock::now();
  ModelMergingSummary summary;
  summary.num_models = others.size();
  FeatureMap features;
  // Models not merged yet, with why their last try failed.
  struct Pending {
    Reconstruction model;
    std::string failure;
  };
  std::vector<Pending> pending;
  for (Reconstruction& other : others) pending.push_back({std::move(other), {}});
  for (bool merged = true; merged;) {
    merged = false;
    // Models whose images main already holds add nothing.
    std::erase_if(pending, [&](const Pending& p) {
      return std::all_of(p.model.Images().begin(), p.model.Images().end(),
                         [&](const auto& e) { return main->Images().contains(e.first); });
    });
    for (auto it = pending.begin(); it != pending.end(); ++it) {
      const Reconstruction& other = it->model;
      std::vector<std::string> names;
      for (const auto& [id, image] : main->Images()) names.push_back(image.name);
      for (const auto& [id, image] : other.Images()) names.push_back(image.name);
      LoadFeatures(image_dir, names, matching, &features);
      const std::vector<MergeCorrespondence> correspondences =
          Correspondences(options, matching, *main, other, features);
      double pixel_scale = 1.0;
      for (const auto& [name, f] : features) {
        if (f) pixel_scale = std::max(pixel_scale, f->scale);
      }
      const MergeTransform transform =
          EstimateMergeTransform(options, *main, other, correspondences, pixel_scale);
      const std::string label = fmt::format("a model of {} images", other.Images().size());
      if (!transform.ok()) {
        it->failure = label + ": " + transform.failure;
        continue;
      }
      if (links != nullptr) AddLinks(*main, other, correspondences, transform.inliers, links);
      const size_t before = main->Images().size();
      AddTransformedModel(other, transform.main_from_other, main);
      summary.num_images_added += main->Images().size() - before;
      summary.merged.push_back(fmt::format("{}: {} of {} correspondences over {} image pairs",
                                           label, transform.inliers.size(), correspondences.size(),
                                           transform.num_supporting_pairs));
      pending.erase(it);
      merged = true;
      break;
    }
  }
  for (const Pending& p : pending) summary.failed.push_back(p.failure);
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace densesfm
