#include "densesfm/mapping/incremental_mapping.h"

#include <algorithm>
#include <fstream>
#include <map>
#include <set>
#include <vector>

#include <spdlog/spdlog.h>

#include "densesfm/io/colmap_model.h"
#include "densesfm/mapping/colmap_database.h"
#include "densesfm/mapping/colmap_process.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/string_util.h"
#include "densesfm/util/threads.h"

namespace densesfm {
namespace {

std::string Arg(double value) { return fmt::format("{}", value); }
std::string Arg(int value) { return std::to_string(value); }

// Every model folder, the one with the most registered images first (ties
// keep COLMAP's order).
std::vector<Reconstruction> ReadModelsBySize(const std::filesystem::path& sparse_dir) {
  std::vector<Reconstruction> models;
  if (!std::filesystem::is_directory(sparse_dir)) return models;
  std::vector<std::filesystem::path> dirs;
  for (const auto& entry : std::filesystem::directory_iterator(sparse_dir)) {
    if (entry.is_directory() && IsColmapModelDir(entry.path())) dirs.push_back(entry.path());
  }
  std::sort(dirs.begin(), dirs.end());
  for (const auto& dir : dirs) models.push_back(ReadColmapModel(dir));
  std::stable_sort(models.begin(), models.end(), [](const auto& a, const auto& b) {
    return a.Images().size() > b.Images().size();
  });
  return models;
}

// The largest model into result->model, the others into other_models.
void KeepModels(std::vector<Reconstruction> models, IncrementalMappingResult* result) {
  result->num_models = models.size();
  result->model = models.empty() ? Reconstruction() : std::move(models.front());
  result->other_models.clear();
  for (size_t i = 1; i < models.size(); ++i) result->other_models.push_back(std::move(models[i]));
}

// COLMAP's pair list (matches_importer) splits lines at whitespace, so an image
// name holding a space would be read as another, unknown image and silently
// never register. Such images go into the database as "densesfm-image-<id>"
// (COLMAP never opens the files: colours are not extracted) and get their real
// names back when the model is read.
std::string DatabaseName(const MappingImage& image) {
  return ContainsWhitespace(image.name) ? fmt::format("densesfm-image-{}", image.image_id)
                                        : image.name;
}

}  // namespace

std::vector<Camera> CamerasForFixedIntrinsicsRetry(const std::vector<Camera>& cameras,
                                                   const Reconstruction& model) {
  auto size_of = [](const Camera& camera) {
    return static_cast<double>(std::max<size_t>(1, std::max(camera.width, camera.height)));
  };
  std::vector<double> relative_focals;
  for (const auto& [camera_id, camera] : model.Cameras()) {
    relative_focals.push_back(camera.MeanFocalLength() / size_of(camera));
  }
  std::sort(relative_focals.begin(), relative_focals.end());
  std::vector<Camera> result = cameras;
  for (Camera& camera : result) {
    const Camera* mapped = model.Cameras().find(camera.camera_id);
    const std::vector<int> focal_idxs = camera.FocalLengthIdxs();
    if (mapped != nullptr && mapped->model_id == camera.model_id) {
      for (const int i : focal_idxs) camera.params[i] = mapped->params[i];
    } else if (!relative_focals.empty()) {
      const double focal = relative_focals[relative_focals.size() / 2] * size_of(camera);
      for (const int i : focal_idxs) camera.params[i] = focal;
    }
    for (const int i : camera.ExtraParamsIdxs()) camera.params[i] = 0.0;
  }
  return result;
}

void IncrementalMappingOptions::Check() const {
  DENSESFM_CHECK_OPTION("mapping", quantization_radius >= 0);
  DENSESFM_CHECK_OPTION("mapping", verification_max_error > 0);
  DENSESFM_CHECK_OPTION("mapping", verification_max_num_trials > 0);
  DENSESFM_CHECK_OPTION("mapping",
                        verification_min_inlier_ratio >= 0 && verification_min_inlier_ratio <= 1);
  DENSESFM_CHECK_OPTION("mapping", min_num_matches >= 5);
  DENSESFM_CHECK_OPTION("mapping", init_max_error > 0);
  DENSESFM_CHECK_OPTION("mapping", abs_pose_max_error > 0);
  DENSESFM_CHECK_OPTION("mapping", filter_max_reproj_error > 0);
  DENSESFM_CHECK_OPTION("mapping", min_model_size >= 2);
  DENSESFM_CHECK_OPTION("mapping", ba_global_ratio >= 1.0);
  DENSESFM_CHECK_OPTION("mapping", ba_global_max_refinements >= 1);
  DENSESFM_CHECK_OPTION("mapping", ba_function_tolerance >= 0.0);
  DENSESFM_CHECK_OPTION("mapping", num_threads == -1 || num_threads > 0);
  DENSESFM_CHECK_OPTION("mapping", colmap_num_threads >= 0);
}

namespace {

// The COLMAP work folder of one mapping run and what its steps share.
struct MappingRun {
  MappingRun(const IncrementalMappingOptions& options, std::filesystem::path work_dir)
      : options(options), work_dir(std::move(work_dir)) {}
  const IncrementalMappingOptions& options;
  const ColmapExecutable colmap = FindColmap();
  const std::filesystem::path work_dir;
  const std::filesystem::path database_path = work_dir / "database.db";
  const std::filesystem::path sparse_dir = work_dir / "sparse";
  const std::filesystem::path log_file = work_dir / "colmap.log";
  const std::string threads = options.colmap_num_threads > 0
                                  ? Arg(options.colmap_num_threads)
                                  : Arg(ResolveThreadCount(options.num_threads));
};

size_t NumMatches(const QuantizedMatches& quantized) {
  size_t total = 0;
  for (const auto& matches : quantized.matches) total += matches.size();
  return total;
}

// The matches quantized to shared keypoints (and capped per pair if asked).
QuantizedMatches QuantizeForMapping(const IncrementalMappingOptions& options,
                                    const std::vector<MappingImage>& images,
                                    const std::vector<ImagePairCoordinateMatches>& pairs) {
  std::map<image_t, double> scales;
  for (const MappingImage& image : images) scales[image.image_id] = image.matching_scale;
  QuantizedMatches quantized = QuantizeMatches(pairs, scales, options.quantization_radius);
  if (options.max_matches_per_pair > 0) {
    const size_t total = NumMatches(quantized);
    const size_t removed = CapMatchesPerPair(pairs, options.max_matches_per_pair, &quantized);
    spdlog::info("mapping: {} of {} quantized matches given to COLMAP (at most ~{} per pair)",
                 total - removed, total, options.max_matches_per_pair);
  }
  return quantized;
}

// The largest per-pair cap c with the sum over pairs of min(matches, c)
// within the budget (at least 1).
size_t PerPairCapForBudget(const QuantizedMatches& quantized, size_t budget) {
  std::vector<size_t> counts;
  counts.reserve(quantized.matches.size());
  for (const auto& matches : quantized.matches) counts.push_back(matches.size());
  std::sort(counts.begin(), counts.end());
  size_t used = 0;
  for (size_t i = 0; i < counts.size(); ++i) {
    const size_t cap = (budget - used) / (counts.size() - i);
    if (counts[i] > cap) return std::max<size_t>(cap, 1);
    used += counts[i];
  }
  return counts.empty() ? 1 : std::max<size_t>(counts.back(), 1);
}

}  // namespace

QuantizedMatches QuantizeForColmap(const std::vector<MappingImage>& images,
                                   const std::vector<ImagePairCoordinateMatches>& pairs,
                                   const IncrementalMappingOptions& options) {
  QuantizedMatches quantized = QuantizeForMapping(options, images, pairs);
  const size_t budget = options.max_total_matches;
  const size_t all = NumMatches(quantized);
  if (budget == 0 || all <= budget) return quantized;
  const size_t cap = PerPairCapForBudget(quantized, budget);
  CapMatchesPerPair(pairs, cap, &quantized);
  spdlog::info(
      "mapping: {} quantized matches exceed mapping.max_total_matches ({}); {} given to COLMAP "
      "(at most ~{} per pair)",
      all, budget, NumMatches(quantized), cap);
  return quantized;
}

namespace {

// Cameras, images, keypoints and matches (verified ones too, unless COLMAP
// verifies them); returns the number of keypoints written.
size_t WriteDatabase(const MappingRun& run, const std::vector<Camera>& cameras,
                     bool prior_focal_length, const std::vector<MappingImage>& images,
                     const std::vector<ImagePairCoordinateMatches>& pairs,
                     const QuantizedMatches& quantized) {
  size_t num_keypoints = 0;
  ColmapDatabase db = ColmapDatabase::Create(run.database_path);
  db.BeginTransaction();
  for (const Camera& camera : cameras) db.WriteCamera(camera, prior_focal_length);
  for (const MappingImage& image : images) {
    db.WriteImage(image.image_id, DatabaseName(image), image.camera_id);
    const auto it = quantized.keypoints.find(image.image_id);
    const std::vector<Eigen::Vector2f> empty;
    const auto& keypoints = it == quantized.keypoints.end() ? empty : it->second;
    db.WriteKeypoints(image.image_id, keypoints);
    num_keypoints += keypoints.size();
  }
  for (size_t p = 0; p < pairs.size(); ++p) {
    const auto& matches = quantized.matches[p];
    if (static_cast<int>(matches.size()) < run.options.min_num_matches) continue;
    db.WriteMatches(pairs[p].image_id1, pairs[p].image_id2, matches);
    if (!run.options.colmap_verification) {
      db.WriteTwoViewGeometry(pairs[p].image_id1, pairs[p].image_id2, matches, /*config=*/3);
    }
  }
  db.CommitTransaction();
  return num_keypoints;
}

// COLMAP's two-view verification (matches_importer) of the pairs written.
void VerifyPairsWithColmap(const MappingRun& run,
                           const std::map<image_t, const MappingImage*>& by_id,
                           const std::vector<ImagePairCoordinateMatches>& pairs,
                           const QuantizedMatches& quantized) {
  const IncrementalMappingOptions& options = run.options;
  const std::filesystem::path pairs_file = run.work_dir / "pairs.txt";
  std::string text;
  for (size_t p = 0; p < pairs.size(); ++p) {
    if (static_cast<int>(quantized.matches[p].size()) < options.min_num_matches) continue;
    text += DatabaseName(*by_id.at(pairs[p].image_id1)) + " " +
            DatabaseName(*by_id.at(pairs[p].image_id2)) + "\n";
  }
  WriteFileAtomically(pairs_file, text);
  spdlog::info("COLMAP two-view verification of {} pairs",
               std::count(text.begin(), text.end(), '\n'));
  RunColmap(run.colmap,
            {"matches_importer", "--database_path", run.database_path.string(), "--match_list_path",
             pairs_file.string(), "--match_type", "pairs", "--SiftMatching.use_gpu", "0",
             "--SiftMatching.num_threads", run.threads, "--SiftMatching.max_error",
             Arg(options.verification_max_error), "--SiftMatching.max_num_trials",
             Arg(options.verification_max_num_trials), "--SiftMatching.min_inlier_ratio",
             Arg(options.verification_min_inlier_ratio), "--SiftMatching.min_num_inliers",
             Arg(options.min_num_matches)},
            run.log_file);
}

void RunMapper(const MappingRun& run, const std::filesystem::path& image_dir,
               const std::filesystem::path& output, bool refine_intrinsics) {
  const IncrementalMappingOptions& options = run.options;
  const std::string refine = refine_intrinsics ? "1" : "0";
  CreateDirectories(output);
  RunColmap(run.colmap,
            {"mapper",
             "--database_path",
             run.database_path.string(),
             "--image_path",
             image_dir.string(),
             "--output_path",
             output.string(),
             "--Mapper.num_threads",
             run.threads,
             "--Mapper.min_num_matches",
             Arg(options.min_num_matches),
             "--Mapper.init_max_error",
             Arg(options.init_max_error),
             "--Mapper.abs_pose_max_error",
             Arg(options.abs_pose_max_error),
             "--Mapper.filter_max_reproj_error",
             Arg(options.filter_max_reproj_error),
             "--Mapper.tri_ignore_two_view_tracks",
             options.ignore_two_view_tracks ? "1" : "0",
             "--Mapper.min_model_size",
             Arg(options.min_model_size),
             "--Mapper.ba_global_images_ratio",
             Arg(options.ba_global_ratio),
             "--Mapper.ba_global_points_ratio",
             Arg(options.ba_global_ratio),
             "--Mapper.ba_global_max_refinements",
             Arg(options.ba_global_max_refinements),
             "--Mapper.ba_local_function_tolerance",
             Arg(options.ba_function_tolerance),
             "--Mapper.ba_global_function_tolerance",
             Arg(options.ba_function_tolerance),
             "--Mapper.ba_refine_focal_length",
             refine,
             "--Mapper.ba_refine_principal_point",
             "0",
             "--Mapper.ba_refine_extra_params",
             refine,
             "--Mapper.extract_colors",
             "0"},
            run.log_file);
}

// Images in any of the models.
size_t NumImagesInModels(const IncrementalMappingResult& result) {
  std::set<image_t> ids;
  for (const auto& [id, image] : result.model.Images()) ids.insert(id);
  for (const Reconstruction& other : result.other_models) {
    for (const auto& [id, image] : other.Images()) ids.insert(id);
  }
  return ids.size();
}

// Maps again with the intrinsics fixed at the first model's focal length
// when images outside the largest model have verified pairs (with it, or
// among themselves: a group the mapper split or lost); the retry's models are
// kept when their largest one is larger, or as large and the models hold more
// images together. The first result stands if the retry fails.
void RetryWithFixedIntrinsics(const MappingRun& run, const std::vector<Camera>& cameras,
                              const std::filesystem::path& image_dir,
                              const std::vector<std::pair<image_t, image_t>>& verified_pairs,
                              IncrementalMappingResult* result) {
  std::set<image_t> registrable_ids;
  for (const auto& [a, b] : verified_pairs) {
    if (!result->model.Images().contains(a)) registrable_ids.insert(a);
    if (!result->model.Images().contains(b)) registrable_ids.insert(b);
  }
  const size_t registrable = registrable_ids.size();
  if (registrable == 0) return;
  spdlog::info(
      "mapping: {} images outside the largest model have verified pairs; "
      "mapping again with the intrinsics fixed at the first model's focal length",
      registrable);
  try {
    {
      ColmapDatabase db = ColmapDatabase::Open(run.database_path);
      for (const Camera& camera : CamerasForFixedIntrinsicsRetry(cameras, result->model)) {
        db.UpdateCamera(camera, /*prior_focal_length=*/true);
      }
    }
    const std::filesystem::path retry_dir = run.work_dir / "sparse-fixed-intrinsics";
    std::filesystem::remove_all(retry_dir);
    RunMapper(run, image_dir, retry_dir, /*refine_intrinsics=*/false);
    IncrementalMappingResult retry;
    KeepModels(ReadModelsBySize(retry_dir), &retry);
    const size_t retry_registered = retry.model.Images().size();
    spdlog::info(
        "mapping: {} images in the largest model with intrinsics refined ({} in all models), {} "
        "with them fixed ({})",
        result->first_pass_registered, NumImagesInModels(*result), retry_registered,
        NumImagesInModels(retry));
    const size_t registered = result->model.Images().size();
    if (retry_registered > registered ||
        (retry_registered == registered && NumImagesInModels(retry) > NumImagesInModels(*result))) {
      result->model = std::move(retry.model);
      result->other_models = std::move(retry.other_models);
      result->num_models = retry.num_models;
      result->fixed_intrinsics_pass = true;
    }
  } catch (const Error& e) {
    spdlog::warn("mapping: the retry with fixed intrinsics failed, keeping the first model: {}",
                 e.what());
  }
}

// Gives the registered images their real names back and lists the images
// outside the largest model.
void FinishModel(const MappingRun& run, const std::vector<MappingImage>& images,
                 const std::map<image_t, const MappingImage*>& by_id, size_t num_pairs,
                 IncrementalMappingResult* result) {
  auto rename = [&](Reconstruction* model) {
    for (const auto& [image_id, image] : model->Images()) {
      const auto it = by_id.find(image_id);
      if (it == by_id.end()) {
        ThrowError("{}: COLMAP returned unknown image id {}", run.sparse_dir.string(), image_id);
      }
      model->GetImage(image_id).name = it->second->name;
    }
  };
  rename(&result->model);
  for (Reconstruction& other : result->other_models) rename(&other);
  if (result->model.Images().empty()) {
    ThrowError("COLMAP registered no images ({} images, {} matched pairs); see {}", images.size(),
               num_pairs, run.log_file.string());
  }
  for (const MappingImage& image : images) {
    if (!result->model.Images().contains(image.image_id)) {
      result->unregistered_images.push_back(image.name);
    }
  }
  if (!result->unregistered_images.empty()) {
    std::string names;
    for (const std::string& n : result->unregistered_images)
      names += (names.empty() ? "" : ", ") + n;
    spdlog::warn("{} of {} images are not in the largest model ({} other models): {}",
                 result->unregistered_images.size(), images.size(), result->other_models.size(),
                 names);
  }
}

}  // namespace

IncrementalMappingResult RunIncrementalMapping(const IncrementalMappingOptions& options,
                                               const std::vector<Camera>& cameras,
                                               bool prior_focal_length,
                                               const std::vector<MappingImage>& images,
                                               const std::vector<ImagePairCoordinateMatches>& pairs,
                                               const std::filesystem::path& image_dir,
                                               const std::filesystem::path& work_dir) {
  options.Check();
  const QuantizedMatches quantized = QuantizeForColmap(images, pairs, options);
  const MappingRun run(options, work_dir);
  CreateDirectories(work_dir);
  std::filesystem::remove(run.database_path);
  std::filesystem::remove_all(run.sparse_dir);
  CreateDirectories(run.sparse_dir);

  std::map<image_t, const MappingImage*> by_id;
  for (const MappingImage& image : images) by_id[image.image_id] = &image;
  IncrementalMappingResult result;
  result.num_keypoints = WriteDatabase(run, cameras, prior_focal_length, images, pairs, quantized);
  if (options.colmap_verification) VerifyPairsWithColmap(run, by_id, pairs, quantized);
  const std::vector<std::pair<image_t, image_t>> verified_pairs = VerifiedPairs(run.database_path);
  result.num_verified_pairs = verified_pairs.size();
  if (result.num_verified_pairs == 0) {
    ThrowError(
        "COLMAP registered no images: no image pair has {} or more verified matches "
        "({} images, {} matched pairs); see {}",
        options.min_num_matches, images.size(), pairs.size(), run.log_file.string());
  }
  spdlog::info("COLMAP incremental mapping of {} images", images.size());
  RunMapper(run, image_dir, run.sparse_dir, options.refine_intrinsics);
  KeepModels(ReadModelsBySize(run.sparse_dir), &result);
  result.first_pass_registered = result.model.Images().size();
  // Not with user-given intrinsics: those are kept as given.
  if (options.refine_intrinsics && options.retry_with_fixed_intrinsics && !prior_focal_length &&
      !result.model.Images().empty()) {
    RetryWithFixedIntrinsics(run, cameras, image_dir, verified_pairs, &result);
  }
  FinishModel(run, images, by_id, pairs.size(), &result);
  return result;
}

}  // namespace densesfm
