#include "densesfm/pipeline/initial_sfm.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <set>
#include <utility>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <spdlog/spdlog.h>

#include "densesfm/mapping/colmap_process.h"
#include "densesfm/pipeline/image_list.h"
#include "densesfm/sfm/track_builder.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

namespace fs = std::filesystem;

class Stopwatch {
 public:
  double Lap() {
    const auto now = std::chrono::steady_clock::now();
    const double seconds = std::chrono::duration<double>(now - last_).count();
    last_ = now;
    return seconds;
  }
  double Total() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

 private:
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point last_ = start_;
};

std::string JoinNames(const std::vector<std::string>& names, size_t max_names = 10) {
  std::string text;
  for (size_t i = 0; i < names.size() && i < max_names; ++i) {
    text += (i ? ", " : "") + names[i];
  }
  if (names.size() > max_names) text += fmt::format(", ... ({} in all)", names.size());
  return text;
}

// Original pixels per matching-resolution pixel: images are only downscaled
// to the matching size, never enlarged (ResizeForMatching).
double MatchingScale(const ListedImage& image, int max_image_size) {
  const double longest = static_cast<double>(std::max(image.width, image.height));
  return longest > max_image_size ? longest / max_image_size : 1.0;
}

// Each point takes the colour of its first observation; every image is read
// once, so memory stays at one decoded image.
void ExtractColors(const fs::path& image_dir, Reconstruction* model) {
  std::map<image_t, std::vector<point3D_t>> points_of_image;
  for (const auto& [point_id, point] : model->Points3D()) {
    if (!point.track.empty()) points_of_image[point.track.front().image_id].push_back(point_id);
  }
  for (const auto& [image_id, point_ids] : points_of_image) {
    const Image& image = model->GetImage(image_id);
    const cv::Mat bgr = cv::imread((image_dir / image.name).string(), cv::IMREAD_COLOR);
    if (bgr.empty()) {
      spdlog::warn("{}: cannot read the image for point colours",
                   (image_dir / image.name).string());
      continue;
    }
    for (const point3D_t point_id : point_ids) {
      Point3D& point = model->GetPoint3D(point_id);
      const Eigen::Vector2d& xy = image.points2D[point.track.front().point2D_idx].xy;
      // COLMAP convention: pixel (c, r) covers [c, c+1) x [r, r+1).
      const int c = std::clamp(static_cast<int>(std::floor(xy.x())), 0, bgr.cols - 1);
      const int r = std::clamp(static_cast<int>(std::floor(xy.y())), 0, bgr.rows - 1);
      const cv::Vec3b v = bgr.at<cv::Vec3b>(r, c);
      point.color = Vector3ub(v[2], v[1], v[0]);
    }
  }
}

}  // namespace

// Pairs with an image outside id_of_name are left out, so that (with the
// model's ids) they cannot split tracks of registered images.
std::vector<ImagePairCoordinateMatches> ToCoordinatePairs(
    const std::vector<PairMatches>& matches, const std::map<std::string, image_t>& id_of_name) {
  std::vector<ImagePairCoordinateMatches> pairs;
  for (const PairMatches& pair : matches) {
    const auto a = id_of_name.find(pair.name_a);
    const auto b = id_of_name.find(pair.name_b);
    if (a == id_of_name.end() || b == id_of_name.end() || a->second == b->second) continue;
    ImagePairCoordinateMatches out{a->second, b->second, {}};
    out.matches.reserve(pair.matches.size());
    for (const PointMatch& m : pair.matches) {
      out.matches.push_back({Eigen::Vector2d(m.xa, m.ya), Eigen::Vector2d(m.xb, m.yb)});
    }
    pairs.push_back(std::move(out));
  }
  return pairs;
}

BundleAdjustmentOptions InitialSfmOptions::DefaultBundleAdjustmentOptions() {
  BundleAdjustmentOptions ba;
  ba.loss = BundleAdjustmentOptions::Loss::kCauchy;
  ba.loss_scale = 1.0;
  ba.filter_max_reproj_error = 3.0;
  ba.min_track_length = 2;
  // COLMAP keeps the principal point at the image centre; dense tracks over
  // the whole image determine it (Herz-Jesus: 1522.8, 1006.7 against the GT's
  // 1520.7, 1006.8, AUC@1 72.7 -> 94.0), and the prior holds it where they do
  // not. Fixed or known intrinsics switch it off with the rest.
  ba.refine_principal_point = true;
  ba.principal_point_prior_px = 10.0;
  // Cameras adjusted with every other or third point, the rest solved one by
  // one against them: Herz-Jesus BA 32 -> 24 s (initial AUC@1 94.13 -> 94.35),
  // dinoSparseRing 36 -> 18 s (AUC@1/3 31.65/73.30 -> 29.91/75.58).
  ba.max_problem_observations = 150000;
  return ba;
}

void InitialSfmOptions::Check() const {
  camera.Check();
  mapping.Check();
  merging.Check();
  triangulation.Check();
  ba.Check();
  DENSESFM_CHECK_OPTION("initial_sfm", matching_max_image_size > 0);
  DENSESFM_CHECK_OPTION("initial_sfm", ba_rounds >= 1);
  DENSESFM_CHECK_OPTION("initial_sfm", num_threads == -1 || num_threads > 0);
  DENSESFM_CHECK_OPTION("initial_sfm", !fix_intrinsics || !camera.camera_params.empty());
}

std::string InitialSfmSummary::Report() const {
  const InitialSfmTimings& t = timings;
  std::string text = fmt::format("{} mode: {} of {} images registered, {} pairs, {} raw matches\n",
                                 known_poses ? "known-pose" : "unknown-pose", num_registered_images,
                                 num_input_images, num_pairs, num_matches);
  if (!unregistered_images.empty()) {
    text += fmt::format("not registered: {}\n", JoinNames(unregistered_images));
  }
  text += fmt::format(
      "{} tracks -> {} triangulated -> {} points, {} observations, mean track length {:.3f}, "
      "mean reprojection error {:.3f} px\n",
      num_tracks, num_triangulated_points, num_points, num_observations, mean_track_length,
      mean_reprojection_error);
  text += fmt::format(
      "time: read {:.2f} s, mapping {:.2f} s, tracks {:.2f} s, triangulation {:.2f} s, BA {:.2f} "
      "s, colours {:.2f} s, total {:.2f} s",
      t.read_matches_seconds, t.mapping_seconds, t.tracks_seconds, t.triangulation_seconds,
      t.ba_seconds, t.colors_seconds, t.total_seconds);
  return text;
}

std::vector<PairMatches> ReadStoredMatches(const MatchStore& store) {
  std::vector<PairMatches> pairs;
  for (PairMatches& pair : store.ReadAll()) {
    if (pair.ok() && !pair.matches.empty()) pairs.push_back(std::move(pair));
  }
  return pairs;
}

InitialSfmResult RunInitialSfm(const InitialSfmOptions& options, const fs::path& image_dir,
                               const std::vector<PairMatches>& matches,
                               const std::optional<Reconstruction>& known_poses,
                               const fs::path& work_dir) {
  const ImageListResult listing = ListInputImages(image_dir);
  for (const std::string& warning : listing.warnings) spdlog::warn("{}", warning);
  return RunInitialSfm(options, image_dir, listing.images, matches, known_poses, work_dir);
}

namespace {

// Checks that every matched image is in the folder and counts the pairs and
// matches; returns the successful pairs that hold matches.
std::vector<PairMatches> UsableMatches(const fs::path& image_dir,
                                       const std::set<std::string>& folder_names,
                                       const std::vector<PairMatches>& matches,
                                       InitialSfmSummary* summary) {
  for (const PairMatches& pair : matches) {
    for (const std::string* name : {&pair.name_a, &pair.name_b}) {
      if (folder_names.count(*name) == 0) {
        ThrowError(
            "{}: matched image '{}' is not in the image folder (matches of another "
            "folder?)",
            image_dir.string(), *name);
      }
    }
    if (pair.ok()) {
      ++summary->num_pairs;
      summary->num_matches += pair.matches.size();
    }
  }
  if (summary->num_matches == 0) {
    ThrowError("{}: no matches: the match store holds no successful pair of these images",
               image_dir.string());
  }
  std::vector<PairMatches> ok_matches;
  for (const PairMatches& pair : matches) {
    if (pair.ok() && !pair.matches.empty()) ok_matches.push_back(pair);
  }
  return ok_matches;
}

// Known poses: the given model's images that are in the folder, without
// points. Returns the image id of each name.
std::map<std::string, image_t> UseKnownPoses(const Reconstruction& known_poses,
                                             const fs::path& image_dir,
                                             const std::set<std::string>& folder_names,
                                             InitialSfmResult* result) {
  std::map<std::string, image_t> id_of_name;
  Reconstruction model = known_poses;
  std::vector<std::string> outside;
  std::vector<image_t> drop;
  for (const auto& [image_id, image] : model.Images()) {
    if (folder_names.count(image.name)) {
      id_of_name[image.name] = image_id;
    } else {
      outside.push_back(image.name);
      drop.push_back(image_id);
    }
  }
  if (id_of_name.empty()) {
    ThrowError(
        "{}: no image of the known-pose model ({} images, e.g. '{}') is in the image "
        "folder; names must match",
        image_dir.string(), model.Images().size(),
        model.Images().empty() ? "" : model.Images().begin()->second.name);
  }
  if (!outside.empty()) {
    spdlog::warn("{} images of the known-pose model are not in {} and are ignored: {}",
                 outside.size(), image_dir.string(), JoinNames(outside));
  }
  for (const image_t id : drop) model.DeleteImage(id);
  result->coarse_model = model;
  model.ClearPoints();
  result->model = std::move(model);
  return id_of_name;
}

// Every camera's starting focal length, one line each; with many cameras
// (one per image) a count per source, the lines at debug level.
void LogFocalPriors(const std::vector<CameraFocalPrior>& priors) {
  constexpr size_t kMaxInfoLines = 8;
  const bool brief = priors.size() > kMaxInfoLines;
  std::map<std::string, size_t> per_source;
  for (const CameraFocalPrior& prior : priors) {
    ++per_source[FocalSourceName(prior.source)];
    if (brief) {
      spdlog::debug("{}", prior.Report());
    } else {
      spdlog::info("{}", prior.Report());
    }
    for (const std::string& image : prior.unreadable_exif) {
      spdlog::warn("EXIF unreadable in {}; the focal length is guessed without it", image);
    }
  }
  if (brief) {
    std::string counts;
    for (const auto& [source, count] : per_source) {
      counts += fmt::format("{}{} from {}", counts.empty() ? "" : ", ", count, source);
    }
    spdlog::info("{} cameras, focal lengths: {}", priors.size(), counts);
  }
}

// Unknown poses: COLMAP's incremental mapper on the quantized matches gives
// the poses (and the coarse model). Returns the image id of each name.
std::map<std::string, image_t> MapUnknownPoses(const InitialSfmOptions& options,
                                               const fs::path& image_dir,
                                               const std::vector<ListedImage>& images,
                                               const std::vector<PairMatches>& ok_matches,
                                               const fs::path& work_dir, Stopwatch* clock,
                                               InitialSfmResult* result) {
  InitialSfmSummary& summary = result->summary;
  std::map<std::string, image_t> id_of_name;
  const CameraSetup setup = SetUpCameras(options.camera, images);
  summary.focal_priors = setup.focal_priors;
  LogFocalPriors(setup.focal_priors);
  std::vector<MappingImage> mapping_images;
  for (size_t i = 0; i < images.size(); ++i) {
    MappingImage m;
    m.image_id = static_cast<image_t>(i + 1);
    m.name = images[i].name;
    m.camera_id = setup.camera_of_image.at(images[i].name);
    m.matching_scale = MatchingScale(images[i], options.matching_max_image_size);
    mapping_images.push_back(m);
    id_of_name[m.name] = m.image_id;
  }
  summary.timings.read_matches_seconds = clock->Lap();
  IncrementalMappingOptions mapping = options.mapping;
  mapping.num_threads = options.num_threads;
  if (setup.intrinsics_known && options.fix_intrinsics) mapping.refine_intrinsics = false;
  IncrementalMappingResult mapped =
      RunIncrementalMapping(mapping, setup.cameras, setup.intrinsics_known, mapping_images,
                            ToCoordinatePairs(ok_matches, id_of_name), image_dir, work_dir);
  summary.mapping_log = (work_dir / "colmap.log").string();
  summary.mapping_first_pass_registered = mapped.first_pass_registered;
  summary.mapping_fixed_intrinsics_retry = mapped.fixed_intrinsics_pass;
  if (options.merging.enabled && !mapped.other_models.empty()) {
    MatchingOptions matching;
    matching.max_image_size = options.matching_max_image_size;
    matching.num_threads = options.num_threads;
    summary.merging = MergeModels(options.merging, matching, image_dir,
                                  std::move(mapped.other_models), &mapped.model,
                                  &result->merge_links);
    spdlog::info("{}", summary.merging.Report());
  }
  summary.timings.mapping_seconds = clock->Lap();
  // COLMAP keeps the database's image ids, but map by name to be safe.
  id_of_name.clear();
  for (const auto& [image_id, image] : mapped.model.Images()) id_of_name[image.name] = image_id;
  result->coarse_model = mapped.model;
  result->model = std::move(mapped.model);
  result->model.ClearPoints();
  return id_of_name;
}

// Tracks from the raw matches of registered images, triangulated into the model.
void TriangulateRawMatches(const InitialSfmOptions& options, const fs::path& image_dir,
                           const std::vector<ImagePairCoordinateMatches>& pairs, Stopwatch* clock,
                           InitialSfmResult* result) {
  InitialSfmSummary& summary = result->summary;
  TrackBuilderOptions track_options;
  track_options.min_track_length = std::max(2, options.triangulation.min_track_length);
  TrackBuilderResult tracks = BuildTracksFromCoordinates(track_options, pairs);
  summary.num_tracks = tracks.tracks.size();
  if (const size_t removed = KeepLongestTracks(options.max_points, &tracks.tracks); removed > 0) {
    spdlog::info("initial SfM: the {} longest of {} tracks triangulated (initial_sfm.max_points)",
                 tracks.tracks.size(), summary.num_tracks);
  }
  summary.timings.tracks_seconds = clock->Lap();

  summary.triangulation = TriangulateTracks(options.triangulation, tracks.tracks, &result->model);
  summary.num_triangulated_points = summary.triangulation.num_points;
  summary.timings.triangulation_seconds = clock->Lap();
  if (result->model.Points3D().empty()) {
    ThrowError(
        "{}: no point could be triangulated from {} tracks ({} rejected by angle, {} by "
        "error, {} by cheirality)",
        image_dir.string(), tracks.tracks.size(), summary.triangulation.num_rejected_angle,
        summary.triangulation.num_rejected_error, summary.triangulation.num_rejected_cheirality);
  }
}

// Bundle adjustment and filtering, repeated while the filter removes
// observations (at most options.ba_rounds). Known poses stay as given.
void AdjustInitialModel(const InitialSfmOptions& options, InitialSfmResult* result) {
  InitialSfmSummary& summary = result->summary;
  BundleAdjustmentOptions ba = options.ba;
  ba.num_threads = options.num_threads;
  std::map<image_t, Rigid3d> fixed_poses;
  if (summary.known_poses) {
    ba.refine_poses = false;
    // Known intrinsics keep their principal point even when refined.
    ba.refine_principal_point = false;
    if (!options.refine_intrinsics_known) ba.FixIntrinsics();
    for (const auto& [image_id, image] : result->model.Images()) {
      fixed_poses[image_id] = image.cam_from_world;
    }
  } else if (options.fix_intrinsics) {
    ba.FixIntrinsics();
  }
  summary.ba = RunBundleAdjustment(ba, &result->model);
  summary.ba_rounds = 1;
  size_t removed_last_round = summary.ba.filter.num_observations_removed;
  while (summary.ba_rounds < options.ba_rounds && removed_last_round > 0) {
    spdlog::info("{}", summary.ba.Report());
    const FilterSummary removed_before = summary.ba.filter;
    summary.ba = RunBundleAdjustment(ba, &result->model);
    removed_last_round = summary.ba.filter.num_observations_removed;
    summary.ba.filter.num_observations_removed += removed_before.num_observations_removed;
    summary.ba.filter.num_points_removed += removed_before.num_points_removed;
    ++summary.ba_rounds;
  }
  // BA re-normalises quaternions even of constant poses; given poses must
  // come back bit for bit.
  for (const auto& [image_id, pose] : fixed_poses) {
    result->model.GetImage(image_id).cam_from_world = pose;
  }
}

// The points of `previous` that observe an image outside `reached`, added to
// `model` with their tracks (new 2-D observations in every image they touch).
void CarryOverUnreachedPoints(const Reconstruction& previous, const std::set<image_t>& reached,
                              Reconstruction* model) {
  for (const auto& [point_id, point] : previous.Points3D()) {
    const bool unreached =
        std::any_of(point.track.begin(), point.track.end(),
                    [&](const TrackElement& e) { return reached.count(e.image_id) == 0; });
    if (unreached) AddPointFrom(previous, point, point.xyz, model);
  }
}

void UpdateModelCounts(InitialSfmResult* result) {
  InitialSfmSummary& summary = result->summary;
  result->model.UpdatePoint3DErrors();
  summary.num_registered_images = result->model.Images().size();
  summary.num_points = result->model.Points3D().size();
  summary.num_observations = result->model.NumObservations();
  summary.mean_track_length = result->model.MeanTrackLength();
  summary.mean_reprojection_error = result->model.ComputeMeanReprojectionError();
}

}  // namespace

InitialSfmResult RunInitialSfm(const InitialSfmOptions& options, const fs::path& image_dir,
                               const std::vector<ListedImage>& images,
                               const std::vector<PairMatches>& matches,
                               const std::optional<Reconstruction>& known_poses,
                               const fs::path& work_dir) {
  options.Check();
  Stopwatch clock;
  InitialSfmResult result;
  InitialSfmSummary& summary = result.summary;
  summary.known_poses = known_poses.has_value();
  summary.num_input_images = images.size();
  std::set<std::string> folder_names;
  for (const ListedImage& image : images) folder_names.insert(image.name);
  std::vector<PairMatches> ok_matches = UsableMatches(image_dir, folder_names, matches, &summary);

  // Image ids of the model the raw matches are triangulated into.
  const std::map<std::string, image_t> id_of_name =
      known_poses
          ? UseKnownPoses(*known_poses, image_dir, folder_names, &result)
          : MapUnknownPoses(options, image_dir, images, ok_matches, work_dir, &clock, &result);
  for (const ListedImage& image : images) {
    if (id_of_name.count(image.name) == 0) summary.unregistered_images.push_back(image.name);
  }
  if (!summary.unregistered_images.empty()) {
    spdlog::warn("{} of {} images have no pose: {}", summary.unregistered_images.size(),
                 images.size(), JoinNames(summary.unregistered_images));
  }
  summary.num_registered_images = result.model.Images().size();
  if (summary.known_poses) summary.timings.read_matches_seconds = clock.Lap();

  ok_matches.insert(ok_matches.end(), result.merge_links.begin(), result.merge_links.end());
  const std::vector<ImagePairCoordinateMatches> pairs = ToCoordinatePairs(ok_matches, id_of_name);
  ok_matches.clear();
  TriangulateRawMatches(options, image_dir, pairs, &clock, &result);
  AdjustInitialModel(options, &result);
  summary.timings.ba_seconds = clock.Lap();
  spdlog::info("{}", summary.ba.Report());

  if (options.extract_colors) ExtractColors(image_dir, &result.model);
  summary.timings.colors_seconds = clock.Lap();

  UpdateModelCounts(&result);
  summary.timings.total_seconds = clock.Total();
  return result;
}

void RetriangulateInitialModel(const InitialSfmOptions& options, const fs::path& image_dir,
                               const std::vector<PairMatches>& matches, InitialSfmResult* result) {
  options.Check();
  Stopwatch clock;
  std::map<std::string, image_t> id_of_name;
  for (const auto& [image_id, image] : result->model.Images()) id_of_name[image.name] = image_id;
  std::vector<PairMatches> ok_matches;
  for (const PairMatches& pair : matches) {
    if (pair.ok() && !pair.matches.empty()) ok_matches.push_back(pair);
  }
  const std::vector<ImagePairCoordinateMatches> pairs = ToCoordinatePairs(ok_matches, id_of_name);
  ok_matches.clear();
  std::set<image_t> reached;
  for (const ImagePairCoordinateMatches& pair : pairs) {
    reached.insert(pair.image_id1);
    reached.insert(pair.image_id2);
  }
  const Reconstruction previous = result->model;
  result->model.ClearPoints();
  TriangulateRawMatches(options, image_dir, pairs, &clock, result);
  CarryOverUnreachedPoints(previous, reached, &result->model);
  AdjustInitialModel(options, result);
  spdlog::info("{}", result->summary.ba.Report());
  if (options.extract_colors) ExtractColors(image_dir, &result->model);
  UpdateModelCounts(result);
}

}  // namespace densesfm
