#include "densesfm/pipeline/reconstruct.h"

#include <sys/resource.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif

#include <algorithm>
#include <chrono>
#include <fstream>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <system_error>
#include <vector>

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <opencv2/imgcodecs.hpp>
#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/spdlog.h>

#include "densesfm/io/colmap_model.h"
#include "densesfm/io/ply.h"
#include "densesfm/matching/learned_matcher.h"
#include "densesfm/matching/match_images.h"
#include "densesfm/matching/match_store.h"
#include "densesfm/pipeline/image_list.h"
#include "densesfm/pipeline/initial_sfm.h"
#include "densesfm/pipeline/run_forecast.h"
#include "densesfm/refinement/sharded_refinement.h"
#include "densesfm/splatting/gaussians.h"
#include "densesfm/splatting/track_extension.h"
#include "densesfm/splatting/trainer.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/progress.h"
#include "densesfm/util/string_util.h"
#include "densesfm/util/threads.h"

#ifdef _OPENMP
#include <omp.h>
#endif

#if __has_include("densesfm/report/report.h")
#include "densesfm/report/report.h"
#define DENSESFM_HAVE_REPORT 1
#else
#define DENSESFM_HAVE_REPORT 0
#endif

namespace densesfm {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr const char* kMarkerFile = ".densesfm";
constexpr const char* kDoneFile = "DONE";
// The matching stage's pair list and how it was selected.
constexpr const char* kPairListFile = "pairs.txt";
constexpr const char* kPairSelectionFile = "pair_selection.json";
// Everything RunReconstruct writes at the top of the output folder; only these
// are removed by --overwrite.
const std::vector<std::string> kOwnedEntries = {
    kMarkerFile,  "stages",        "sparse",       "sparse-txt",  "sparse.tmp", "sparse-txt.tmp",
    "points.ply", "gaussians.ply", "summary.json", "report.html", "logs"};

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

json ReadJsonFile(const fs::path& path) {
  try {
    return json::parse(ReadFileToString(path));
  } catch (const json::exception& e) {  // parse_error, out_of_range (overflow)
    ThrowError("{}: invalid JSON ({})", path.string(), e.what());
  }
}

void WriteModelDir(const Reconstruction& model, const fs::path& dir, ModelFormat format) {
  WriteFolderAtomically(dir, [&](const fs::path& temp) { WriteColmapModel(model, temp, format); });
}

json HistogramJson(const std::map<size_t, size_t>& histogram) {
  json out = json::object();
  for (const auto& [length, count] : histogram) out[std::to_string(length)] = count;
  return out;
}

// eval/model_stats.h is not used: refinement_loop.h declares another
// densesfm::ModelStatistics, and both headers cannot be included together.
json ModelJson(const Reconstruction& model) {
  const std::map<size_t, size_t> histogram = model.TrackLengthHistogram();
  return {{"cameras", model.Cameras().size()},
          {"registered_images", model.Images().size()},
          {"points", model.Points3D().size()},
          {"observations", model.NumObservations()},
          {"mean_track_length", model.MeanTrackLength()},
          {"mean_reprojection_error_px", model.ComputeMeanReprojectionError()},
          {"track_length_histogram", HistogramJson(histogram)}};
}

// A stage folder: built in "<name>.tmp", renamed into place after DONE.
class Stage {
 public:
  Stage(const fs::path& stages_dir, std::string name)
      : name_(std::move(name)), dir_(stages_dir / name_), temp_(stages_dir / (name_ + ".tmp")) {}
  const std::string& name() const { return name_; }
  const fs::path& dir() const { return dir_; }
  bool Done() const { return fs::exists(dir_ / kDoneFile); }
  const fs::path& BeginTemp() const {
    RemoveAll(temp_);
    CreateDirectories(temp_);
    return temp_;
  }
  void Commit(const json& stage_json) const {
    WriteFileAtomically(temp_ / "stage.json", stage_json.dump(2) + "\n");
    WriteFileAtomically(temp_ / kDoneFile, "");
    ReplaceFolder(temp_, dir_);
  }
  json ReadStageJson() const { return ReadJsonFile(dir_ / "stage.json"); }

 private:
  std::string name_;
  fs::path dir_;
  fs::path temp_;
};

constexpr const char* kMatchesStage = "matches";
constexpr const char* kInitialStage = "initial";
constexpr const char* kExtendedStage = "extended";
std::string RefinedStage(int iteration) { return fmt::format("refined-{}", iteration + 1); }

// The stage folders under OUTPUT/stages. Stages find each other's results
// here by stage name, never through paths built from another stage's folder.
class StageStore {
 public:
  // match_store: one filled beforehand (ReconstructOptions::match_store).
  explicit StageStore(fs::path dir, fs::path match_store = {})
      : dir_(std::move(dir)), match_store_(std::move(match_store)) {}
  Stage Get(const std::string& name) const { return Stage(dir_, name); }
  // The match store is resumable pair by pair, so it lives in its stage
  // folder directly, unless the run was given one.
  MatchStore Matches() const {
    return MatchStore(match_store_.empty() ? dir_ / kMatchesStage : match_store_);
  }
  // The model a finished stage wrote.
  Reconstruction ReadModel(const std::string& name) const {
    return ReadColmapModel(dir_ / name / "model");
  }
  // Another file a finished stage wrote.
  fs::path File(const std::string& name, const std::string& file) const {
    return dir_ / name / file;
  }

 private:
  fs::path dir_;
  fs::path match_store_;
};

void ReleaseFreeMemory() {
#ifdef __GLIBC__
  // The heap keeps what earlier stages freed; returning it lets the next
  // stage's peak show what that stage uses.
  malloc_trim(0);
#endif
}

// Times a stage and records its peak memory.
class StageClock {
 public:
  StageClock() : start_(std::chrono::steady_clock::now()), cpu_start_(CpuSeconds()) {
    ReleaseFreeMemory();
    ResetPeakRss();
  }
  json Finish(json stats) const {
    return {{"wall_seconds", SecondsSince(start_)},
            {"cpu_seconds", CpuSeconds() - cpu_start_},
            {"peak_rss_mb", PeakRssMegabytes()},
            {"stats", std::move(stats)}};
  }

 private:
  std::chrono::steady_clock::time_point start_;
  double cpu_start_;
};

// Sends the run's log lines to OUTPUT/logs/reconstruct.log as well, at debug
// level or finer (each failed pair, for one), whatever --log-level shows on
// the terminal.
class RunLog {
 public:
  explicit RunLog(const fs::path& file) {
    logger_ = spdlog::default_logger();
    old_level_ = logger_->level();
    for (auto& sink : logger_->sinks()) {
      old_sink_levels_.push_back(sink->level());
      sink->set_level(old_level_);
    }
    sink_ = std::make_shared<spdlog::sinks::basic_file_sink_mt>(file.string(), false);
    sink_->set_level(spdlog::level::debug);
    logger_->sinks().push_back(sink_);
    logger_->set_level(std::min(old_level_, spdlog::level::debug));
  }
  ~RunLog() {
    auto& sinks = logger_->sinks();
    sinks.erase(std::remove(sinks.begin(), sinks.end(), sink_), sinks.end());
    for (size_t i = 0; i < sinks.size() && i < old_sink_levels_.size(); ++i) {
      sinks[i]->set_level(old_sink_levels_[i]);
    }
    logger_->set_level(old_level_);
  }
  RunLog(const RunLog&) = delete;
  RunLog& operator=(const RunLog&) = delete;

 private:
  std::shared_ptr<spdlog::logger> logger_;
  std::shared_ptr<spdlog::sinks::basic_file_sink_mt> sink_;
  spdlog::level::level_enum old_level_;
  std::vector<spdlog::level::level_enum> old_sink_levels_;
};

bool IsInside(const fs::path& child, const fs::path& parent) {
  const fs::path c = fs::weakly_canonical(child), p = fs::weakly_canonical(parent);
  auto [pend, cit] = std::mismatch(p.begin(), p.end(), c.begin(), c.end());
  return pend == p.end();
}

// What must match for a resumed run to continue the same computation
// (thread counts do not change results).
json RunIdentity(const ReconstructOptions& options, const std::vector<ListedImage>& images) {
  json config = PipelineConfigToJson(options.config);
  config.erase("threads");
  json names = json::array();
  json hashes = json::object();
  for (const ListedImage& image : images) {
    names.push_back(image.name);
    hashes[image.name] = fmt::format("{:016x}", image.content_hash);
  }
  json identity = {{"images", fs::weakly_canonical(options.image_dir).string()},
                   {"image_names", std::move(names)},
                   {"image_hashes", std::move(hashes)},
                   {"known_poses", options.known_poses.empty()
                                       ? std::string()
                                       : fs::weakly_canonical(options.known_poses).string()},
                   {"config", config}};
  if (!options.match_store.empty()) {
    identity["match_store"] = fs::weakly_canonical(options.match_store).string();
  }
  return identity;
}

// Why a run cannot be resumed by one with `current` identity, in the user's
// terms; empty when they match. The parts are checked from the most to the
// least fundamental, so a new photo is reported as a new photo, not as an
// unknown image hash.
std::optional<std::string> IdentityDifference(const json& previous, const json& current) {
  const auto part = [](const json& identity, const char* key) {
    return identity.contains(key) ? identity.at(key) : json();
  };
  if (part(previous, "images") != part(current, "images")) return "the image folder is another one";
  if (part(previous, "known_poses") != part(current, "known_poses")) {
    return "--known-poses names another model";
  }
  if (part(previous, "match_store") != part(current, "match_store")) {
    return "--matches names another match store";
  }
  const json names = part(current, "image_names");
  if (part(previous, "image_names") != names) {
    return fmt::format("the image set differs ({} images now, {} in that run)", names.size(),
                       part(previous, "image_names").size());
  }
  const json hashes = part(current, "image_hashes");
  const json old_hashes = part(previous, "image_hashes");
  if (old_hashes.is_null())
    return "that run did not record the images' contents (an older densesfm)";
  for (const auto& [name, hash] : hashes.items()) {
    if (!old_hashes.contains(name) || old_hashes.at(name) != hash) {
      return fmt::format("image '{}' changed since that run", name);
    }
  }
  const json diff = json::diff(part(previous, "config"), part(current, "config"));
  if (!diff.empty()) {
    std::string key = diff[0].value("path", std::string());
    std::replace(key.begin(), key.end(), '/', '.');
    return fmt::format("option '{}' differs", key.empty() ? "config" : key.substr(1));
  }
  if (previous != current) return "its recorded inputs differ";
  return std::nullopt;
}

cv::Mat LoadImageOrThrow(const fs::path& image_dir, const Image& image, const Camera& camera) {
  const fs::path path = image_dir / image.name;
  // IMREAD_COLOR applies the EXIF orientation, as the image listing and matcher see it.
  cv::Mat mat = cv::imread(path.string(), cv::IMREAD_COLOR);
  if (mat.empty()) ThrowError("{}: cannot read image", path.string());
  if (static_cast<size_t>(mat.cols) != camera.width ||
      static_cast<size_t>(mat.rows) != camera.height) {
    ThrowError("{}: image is {}x{} but its camera {} is {}x{}", path.string(), mat.cols, mat.rows,
               camera.camera_id, camera.width, camera.height);
  }
  return mat;
}

// The pair list of the matching stage. It is selected once and kept in the
// stage folder with its summary, so a resumed run matches the same pairs
// without repeating the selection (on hundreds of images, minutes of SIFT
// verification).
std::vector<ImagePair> SelectOrReusePairs(const ReconstructOptions& options,
                                          const PipelineConfig& config,
                                          const std::vector<std::string>& names, const Stage& stage,
                                          PairSelectionSummary* selection) {
  const fs::path pair_file = stage.dir() / kPairListFile;
  const fs::path selection_file = stage.dir() / kPairSelectionFile;
  if (fs::exists(pair_file) && fs::exists(selection_file)) {
    std::vector<ImagePair> pairs = ReadPairsFile(pair_file, names);
    const json stored = ReadJsonFile(selection_file);
    selection->method = stored.at("method").get<std::string>();
    selection->seconds = stored.at("seconds").get<double>();
    selection->num_verified_candidates = stored.at("verified_pairs").get<size_t>();
    selection->num_pairs = pairs.size();
    spdlog::info("pair selection ({}): {} pairs, the interrupted run's list ({})",
                 selection->method, pairs.size(), pair_file.string());
    return pairs;
  }
  std::vector<ImagePair> pairs = SelectPairs(options.image_dir, names, config.matching, selection);
  spdlog::info("pair selection ({}): {} pairs in {:.1f} s{}", selection->method,
               selection->num_pairs, selection->seconds,
               selection->num_verified_candidates > 0
                   ? fmt::format(", {} retrieved pairs verified", selection->num_verified_candidates)
                   : "");
  WritePairsFile(pair_file, pairs,
                 fmt::format("pairs of {} images matched by this run: NAME_A NAME_B per line",
                             names.size()));
  const json stored = {{"method", selection->method},
                       {"seconds", selection->seconds},
                       {"verified_pairs", selection->num_verified_candidates}};
  WriteFileAtomically(selection_file, stored.dump(2) + "\n");
  return pairs;
}

json RunMatchingStage(const ReconstructOptions& options, const PipelineConfig& config,
                      const std::vector<std::string>& names, const MatchStore& store,
                      const Stage& stage) {
  spdlog::info("stage matches: {} images, matcher {}, max image size {}", names.size(),
               config.matching.matcher, config.matching.max_image_size);
  StageClock clock;
  // The store itself is resumable pair by pair, so it lives in the stage
  // folder directly; DONE marks that every pair was attempted.
  CreateDirectories(stage.dir());
  PairSelectionSummary selection;
  const std::vector<ImagePair> pairs = SelectOrReusePairs(options, config, names, stage, &selection);
  const MatchSummary s = MatchImages(options.image_dir, names, pairs, config.matching, store);
  json info = clock.Finish({{"pairs", s.num_pairs},
                            {"pair_selection", selection.method},
                            {"pair_selection_seconds", selection.seconds},
                            {"retrieval_verified_pairs", selection.num_verified_candidates},
                            {"computed", s.num_computed},
                            {"already_stored", s.num_skipped},
                            {"failed", s.num_failed},
                            {"matches", s.num_matches}});
  WriteFileAtomically(stage.dir() / "stage.json", info.dump(2) + "\n");
  WriteFileAtomically(stage.dir() / kDoneFile, "");
  spdlog::info("stage matches: {} pairs, {} failed, {} matches", s.num_pairs, s.num_failed,
               s.num_matches);
  return info;
}

json RunInitialStage(const ReconstructOptions& options, const PipelineConfig& config,
                     const std::vector<ListedImage>& images, const StageStore& store,
                     const Stage& stage) {
  spdlog::info("stage initial: {} mode",
               options.known_poses.empty() ? "unknown-pose" : "known-pose");
  StageClock clock;
  std::optional<Reconstruction> known;
  if (!options.known_poses.empty()) known = ReadColmapModel(options.known_poses);
  const std::vector<PairMatches> matches = ReadStoredMatches(store.Matches());
  if (matches.empty()) {
    ThrowError("{}: no image pair could be matched; the photos may not overlap",
               options.image_dir.string());
  }
  const fs::path work = stage.dir().string() + ".work";
  RemoveAll(work);
  InitialSfmOptions sfm_options = config.initial_sfm;
  if (known) sfm_options.fix_intrinsics = false;
  InitialSfmResult result =
      RunInitialSfm(sfm_options, options.image_dir, images, matches, known, work);
  json rescue;
  if (config.rescue_images) {
    const SparseRescueSummary r =
        RescueInitialModel(config.rescue, config.matching, options.image_dir, images, &result);
    if (r.num_candidates > 0) rescue = SparseRescueJson(r);
  }
  json pose_guided;
  if (config.pose_guided.enabled) {
    const PoseGuidedSummary p =
        MatchPoseGuidedPairs(config.pose_guided, config.matching, sfm_options, options.image_dir,
                             matches, work, &result);
    spdlog::info("{}", p.Report());
    pose_guided = PoseGuidedJson(p);
  }
  const InitialSfmSummary& s = result.summary;
  const fs::path temp = stage.BeginTemp();
  WriteColmapModel(result.model, temp / "model", ModelFormat::kBinary);
  WriteColmapModel(result.coarse_model, temp / "coarse", ModelFormat::kBinary);
  if (fs::exists(work / "colmap.log")) fs::copy_file(work / "colmap.log", temp / "colmap.log");
  json stats = {{"known_poses", s.known_poses},
                {"input_images", s.num_input_images},
                {"pairs", s.num_pairs},
                {"matches", s.num_matches},
                {"registered_images", s.num_registered_images},
                {"unregistered_images", s.unregistered_images},
                {"tracks", s.num_tracks},
                {"triangulated_points", s.num_triangulated_points},
                {"points", s.num_points},
                {"observations", s.num_observations},
                {"mean_track_length", s.mean_track_length},
                {"mean_reprojection_error_px", s.mean_reprojection_error},
                {"ba_initial_mean_reprojection_error_px", s.ba.initial_mean_reproj_error},
                {"ba_final_mean_reprojection_error_px", s.ba.final_mean_reproj_error},
                {"ba", s.ba.Report()},
                {"ba_rounds", s.ba_rounds},
                {"mapping_seconds", s.timings.mapping_seconds},
                {"mapping_first_pass_registered", s.mapping_first_pass_registered},
                {"mapping_fixed_intrinsics_retry", s.mapping_fixed_intrinsics_retry}};
  if (!s.focal_priors.empty()) stats["cameras"] = CameraFocalPriorsJson(s.focal_priors);
  if (s.merging.num_models > 0) stats["model_merging"] = ModelMergingJson(s.merging);
  if (!rescue.is_null()) stats["rescue"] = std::move(rescue);
  if (!pose_guided.is_null()) stats["pose_guided_matching"] = std::move(pose_guided);
  const json info = clock.Finish(std::move(stats));
  stage.Commit(info);
  RemoveAll(work);
  for (const std::string& line : Split(s.Report(), '\n')) {
    if (!Trim(line).empty()) spdlog::info("{}", line);
  }
  return info;
}

json RunExtensionStage(const ReconstructOptions& options, const PipelineConfig& config,
                       Reconstruction* model, const Stage& stage) {
  spdlog::info("stage extended: {} Gaussian-splatting iterations on {} images",
               config.gaussians.num_iterations, model->Images().size());
  StageClock clock;
  std::vector<TrainingImage> images;
  for (const auto& [id, image] : model->Images()) {
    images.push_back({id, LoadImageOrThrow(options.image_dir, image, model->CameraOf(image))});
  }
  GaussianTrainer trainer(*model, images, config.gaussians);
  images.clear();  // The trainer keeps its own resized copies.
  double last_loss = 0.0;
  {
    ProgressBar bar("gaussian training", static_cast<size_t>(config.gaussians.num_iterations));
    trainer.Train([&](int iteration, double loss, size_t num_gaussians) {
      last_loss = loss;
      bar.Tick();
      if (iteration % 10 == 0) {
        bar.SetStatus(fmt::format("loss {:.4f}, {} Gaussians", loss, num_gaussians));
      }
    });
  }
  const TrackExtensionReport r =
      ExtendTracks(trainer.gaussians(), trainer.sfm_info(), config.extension, model);
  const fs::path temp = stage.BeginTemp();
  WriteColmapModel(*model, temp / "model", ModelFormat::kBinary);
  WriteGaussiansPly(temp / "gaussians.ply", trainer.gaussians());
  const TrainingTimings& t = trainer.timings();
  json stats = {{"iterations", t.iterations},
                {"final_loss", last_loss},
                {"gaussians", trainer.gaussians().size()},
                {"sfm_gaussians", trainer.gaussians().num_fixed},
                {"training_ms",
                 {{"forward", t.forward},
                  {"backward", t.backward},
                  {"loss", t.loss},
                  {"adam", t.adam},
                  {"densify", t.densify}}},
                {"visible_candidates", r.visible_candidates},
                {"rejected_projection", r.rejected_projection},
                {"rejected_geometry", r.rejected_geometry},
                {"observations_added", r.observations_added},
                {"tracks_extended", r.tracks_extended},
                {"mean_track_length_before", r.mean_track_length_before},
                {"mean_track_length_after", r.mean_track_length_after},
                {"track_length_histogram_before", HistogramJson(r.histogram_before)},
                {"track_length_histogram_after", HistogramJson(r.histogram_after)},
                {"visibility_ms_per_view", r.visibility_ms_per_view}};
  const json info = clock.Finish(std::move(stats));
  stage.Commit(info);
  spdlog::info(
      "stage extended: {} observations added to {} tracks, mean track length {:.2f} -> {:.2f}",
      r.observations_added, r.tracks_extended, r.mean_track_length_before,
      r.mean_track_length_after);
  return info;
}

// The options of refinement iteration `iteration` alone: one stage per
// iteration so that each is resumable; the per-iteration windows and
// thresholds are picked here as the loop would.
IterativeRefinementOptions RefinementStageOptions(const ReconstructOptions& options,
                                                  const PipelineConfig& config, int iteration,
                                                  const Reconstruction& model,
                                                  const StageStore& store) {
  const IterativeRefinementOptions& all = config.refinement;
  IterativeRefinementOptions one = all;
  one.num_iterations = 1;
  one.first_iteration_number = iteration + 1;
  one.refinement = all.RefinementForIteration(iteration);
  if (all.keep_matched_keypoints) {
    // The extension appends its keypoints, so an image's first keypoints
    // are the ones the initial SfM matched.
    const Reconstruction initial = store.ReadModel(kInitialStage);
    for (const auto& [id, image] : model.Images()) {
      const Image* before = initial.FindImageWithName(image.name);
      if (before != nullptr) {
        one.refinement.fixed_keypoints_below[id] = static_cast<point2D_t>(before->points2D.size());
      }
    }
  }
  one.search_windows = {one.refinement.matcher.search_window};
  one.reference_windows = {one.refinement.matcher.reference_window};
  one.filter_max_reproj_errors = {all.FilterThresholdForIteration(iteration)};
  // Triangulation task: the given poses (and intrinsics) are ground truth.
  one.known_poses = !options.known_poses.empty();
  return one;
}

ImageLoader ModelImageLoader(const fs::path& image_dir, const Reconstruction* model) {
  return [model, image_dir](image_t id) {
    const Image& image = model->GetImage(id);
    return LoadImageOrThrow(image_dir, image, model->CameraOf(image));
  };
}

// Chunks of a sharded track matching of a refinement stage (--refine-shard),
// beside the stage folder until the stage is finished.
fs::path TrackShardDir(const Stage& stage) {
  return stage.dir().parent_path() / (stage.name() + ".shards");
}

// Refines one shard of the stage's tracks into its chunk file.
void RunRefinementShard(const ReconstructOptions& options, const PipelineConfig& config,
                        int iteration, const Shard& shard, const StageStore& store,
                        const Reconstruction& model, const Stage& stage) {
  const IterativeRefinementOptions one =
      RefinementStageOptions(options, config, iteration, model, store);
  const TrackShardResult result = WriteTrackShard(one, ModelImageLoader(options.image_dir, &model),
                                                  model, shard, TrackShardDir(stage));
  spdlog::info("stage {}: track shard {}: {}", stage.name(), shard.ToString(), result.report);
}

json RunRefinementStage(const ReconstructOptions& options, const PipelineConfig& config,
                        int iteration, const std::vector<ListedImage>& images,
                        const StageStore& store, Reconstruction* model, const Stage& stage) {
  spdlog::info("stage {}: track refinement, bundle adjustment, filter", stage.name());
  StageClock clock;
  const IterativeRefinementOptions one =
      RefinementStageOptions(options, config, iteration, *model, store);
  const ImageLoader loader = ModelImageLoader(options.image_dir, model);
  WriteResumableChunks(one, loader, *model, TrackShardDir(stage));
  int num_shards = 0;
  const TrackSteps sharded = TrackStepsFromChunks(one, TrackShardDir(stage), loader, &num_shards);
  const double error_before = model->ComputeMeanReprojectionError();
  const ObservationErrors errors_before = ComputeObservationErrors(*model);
  std::unique_ptr<ProgressBar> bar;
  std::mutex bar_mutex;
  const IterativeRefinementSummary s = RunIterativeRefinement(
      one, loader, model,
      [&](size_t done, size_t total) {
        const std::lock_guard<std::mutex> lock(bar_mutex);
        if (!bar)
          bar = std::make_unique<ProgressBar>(fmt::format("refinement {}", iteration + 1), total);
        if (done > bar->done()) bar->Tick(done - bar->done());
        // Finished with the matching, before the bundle adjustment logs.
        if (done >= total) bar->Finish();
      },
      {}, sharded);
  if (bar) bar->Finish();
  // Unknown-pose runs, after the first iteration (as the release does).
  json reregistration;
  if (iteration == 0 && config.reregister_images && !one.known_poses) {
    const BundleAdjustmentOptions ba = one.BundleAdjustmentForIteration(0);
    ReregistrationOptions rereg = config.reregistration;
    rereg.max_image_size = config.matching.max_image_size;
    reregistration = ReregistrationJson(ReregisterAndAdjust(
        rereg, options.image_dir, images, [&store] { return ReadStoredMatches(store.Matches()); },
        one.run_bundle_adjustment ? &ba : nullptr, model));
  }
  const fs::path temp = stage.BeginTemp();
  WriteColmapModel(*model, temp / "model", ModelFormat::kBinary);
  json stats = {{"search_window", one.search_windows[0]},
                {"reference_window", one.reference_windows[0]},
                {"filter_max_reproj_error_px", one.filter_max_reproj_errors[0]},
                {"feature_seconds", s.feature_seconds},
                {"mean_reprojection_error_before_px", error_before},
                {"mean_reprojection_error_after_px", model->ComputeMeanReprojectionError()},
                {"observations", model->NumObservations()}};
  // The stage's effect on the measurements it kept, free of what its filter
  // removed and what re-registration added.
  const SharedObservationErrors shared = CompareObservationErrors(errors_before, *model);
  stats["same_observations"] = {{"count", shared.num_observations},
                                {"before_px", shared.mean_before_px},
                                {"after_px", shared.mean_after_px}};
  if (!reregistration.is_null()) stats["reregistration"] = std::move(reregistration);
  if (num_shards > 0) stats["track_shards"] = num_shards;
  if (!s.iterations.empty()) {
    const IterationSummary& it = s.iterations[0];
    const TrackRefinementStats& r = it.refinement;
    stats["tracks"] = r.num_tracks;
    stats["tracks_refined"] = r.num_tracks_refined;
    stats["observations_moved"] = r.num_observations_moved;
    stats["mean_movement_px"] = r.mean_movement_px;
    stats["match_seconds"] = r.match_seconds;
    stats["retriangulated_points"] = it.num_retriangulated;
    stats["refiner_rounds"] = it.num_refiner_rounds;
    stats["bundle_adjustment_seconds"] = it.bundle_adjustment_seconds;
    if (one.ray_refinement) stats["ray_refinement"] = RayRefinementJson(it.ray);
    if (one.photometric_polish) {
      const PhotometricPolishStats& p = it.polish;
      stats["polish"] = {{"queries", p.num_queries},         {"aligned", p.num_aligned},
                         {"no_affine", p.num_no_affine},     {"left_window", p.num_left_window},
                         {"aperture", p.num_aperture},       {"low_zncc", p.num_low_zncc},
                         {"mean_shift_px", p.mean_shift_px}, {"seconds", p.seconds}};
    }
  }
  if (!s.bundle_adjustment.empty()) {
    // Every refiner round {BA, filter}: error before the first, after the last.
    stats["ba_initial_mean_reprojection_error_px"] =
        s.bundle_adjustment.front().initial_mean_reproj_error;
    stats["ba_final_mean_reprojection_error_px"] =
        s.bundle_adjustment.back().final_mean_reproj_error;
    size_t observations = 0, points = 0;
    for (const BundleAdjustmentSummary& b : s.bundle_adjustment) {
      observations += b.filter.num_observations_removed;
      points += b.filter.num_points_removed;
    }
    stats["filtered_observations"] = observations;
    stats["filtered_points"] = points;
  }
  const json info = clock.Finish(std::move(stats));
  stage.Commit(info);
  RemoveAll(TrackShardDir(stage));
  return info;
}

}  // namespace

double PeakRssMegabytes() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (!StartsWith(line, "VmHWM:")) continue;
    const auto tokens = SplitWhitespace(line);
    if (tokens.size() >= 2) {
      if (const auto kb = ParseUnsigned(tokens[1])) return static_cast<double>(*kb) / 1024.0;
    }
  }
  return 0.0;
}

double CpuSeconds() {
  // The process and the programs it ran to completion (COLMAP's mapper).
  double seconds = 0.0;
  for (const int who : {RUSAGE_SELF, RUSAGE_CHILDREN}) {
    rusage usage{};
    if (getrusage(who, &usage) != 0) continue;
    for (const timeval& t : {usage.ru_utime, usage.ru_stime}) {
      seconds += static_cast<double>(t.tv_sec) + 1e-6 * static_cast<double>(t.tv_usec);
    }
  }
  return seconds;
}

bool ResetPeakRss() {
  // "5" resets the peak RSS counter (proc(5), Linux >= 4.0).
  std::ofstream out("/proc/self/clear_refs");
  out << "5";
  out.flush();
  return static_cast<bool>(out);
}

bool PrepareOutputFolder(const fs::path& output, bool resume, bool overwrite) {
  std::error_code ec;
  if (fs::exists(output, ec) && !fs::is_directory(output, ec)) {
    ThrowError("{}: output exists and is not a folder", output.string());
  }
  CreateDirectories(output);
  std::vector<std::string> entries;
  for (const auto& entry : fs::directory_iterator(output, ec)) {
    entries.push_back(entry.path().filename().string());
  }
  if (ec) ThrowError("{}: cannot list output folder: {}", output.string(), ec.message());
  std::sort(entries.begin(), entries.end());
  const bool previous = fs::exists(output / kMarkerFile);
  if (previous && resume && !overwrite) return true;
  if (!entries.empty() && !overwrite) {
    if (previous) {
      ThrowError(
          "{}: holds a previous densesfm reconstruction; pass --resume to continue it or "
          "--overwrite to replace it",
          output.string());
    }
    ThrowError(
        "{}: folder is not empty and is not a densesfm output (it holds '{}'); choose a "
        "new or empty folder, or pass --overwrite",
        output.string(), entries.front());
  }
  for (const std::string& name : kOwnedEntries) RemoveAll(output / name);
  if (resume) spdlog::info("{}: nothing to resume, starting a new reconstruction", output.string());
  WriteFileAtomically(output / kMarkerFile, "densesfm reconstruct output folder\n");
  return false;
}

std::string ReconstructResult::Report() const {
  const json& m = summary.at("model");
  std::string text = fmt::format(
      "registered {} of {} images, {} points, {} observations, mean track length {:.2f}, "
      "mean reprojection error {:.3f} px\n",
      m.at("registered_images").get<size_t>(), summary.at("input").at("images").get<size_t>(),
      m.at("points").get<size_t>(), m.at("observations").get<size_t>(),
      m.at("mean_track_length").get<double>(), m.at("mean_reprojection_error_px").get<double>());
  std::string stages;
  for (const json& s : summary.at("stages")) {
    stages += fmt::format("{}{} {}{}", stages.empty() ? "" : ", ", s.at("name").get<std::string>(),
                          ProgressBar::FormatDuration(s.at("wall_seconds").get<double>()),
                          s.at("resumed").get<bool>() ? " (resumed)" : "");
  }
  text += fmt::format("stages: {}; total {}, peak memory {:.0f} MiB\n", stages,
                      ProgressBar::FormatDuration(summary.at("total_seconds").get<double>()),
                      summary.at("peak_rss_mb").get<double>());
  return text;
}

json SparseRescueJson(const SparseRescueSummary& summary) {
  return {{"candidates", summary.num_candidates},
          {"registered", summary.registered},
          {"failed", summary.failed},
          {"points_added", summary.num_points_added},
          {"seconds", summary.seconds}};
}

json ModelMergingJson(const ModelMergingSummary& summary) {
  return {{"further_models", summary.num_models},
          {"merged", summary.merged},
          {"failed", summary.failed},
          {"images_added", summary.num_images_added},
          {"seconds", summary.seconds}};
}

json PoseGuidedJson(const PoseGuidedSummary& summary) {
  json out = {{"candidate_pairs", summary.num_candidates},
              {"matched_pairs", summary.num_matched},
              {"matches", summary.num_matches},
              {"seconds", summary.seconds}};
  if (!summary.skipped.empty()) out["skipped"] = summary.skipped;
  return out;
}

json CameraFocalPriorsJson(const std::vector<CameraFocalPrior>& priors) {
  json cameras = json::array();
  for (const CameraFocalPrior& prior : priors) {
    json camera = {{"camera_id", prior.camera_id}, {"width", prior.width},
                   {"height", prior.height},       {"images", prior.num_images},
                   {"focal_px", prior.focal_px},   {"focal_source", FocalSourceName(prior.source)}};
    if (prior.source == FocalSource::kExif35mm || prior.source == FocalSource::kExifSensorTable) {
      camera["exif_image"] = prior.image;
      camera["exif_make"] = prior.make;
      camera["exif_model"] = prior.model;
    }
    if (prior.num_images_other_focal > 0) {
      camera["images_with_other_exif_focal"] = prior.num_images_other_focal;
    }
    if (!prior.unreadable_exif.empty()) camera["unreadable_exif"] = prior.unreadable_exif;
    cameras.push_back(std::move(camera));
  }
  return cameras;
}

json RayRefinementJson(const RayRefinementStats& stats) {
  if (stats.num_tracks == 0) return nullptr;
  return {{"tracks", stats.num_tracks},
          {"refined", stats.num_refined},
          {"deleted", stats.num_deleted},
          {"flat", stats.num_flat},
          {"low_score", stats.num_low_score},
          {"ambiguous", stats.num_ambiguous},
          {"at_range_end", stats.num_at_range_end},
          {"observations_moved", stats.num_observations_moved},
          {"mean_movement_px", stats.mean_movement_px},
          {"views_removed", stats.num_views_removed},
          {"views_kept", stats.num_views_kept},
          {"mean_score", stats.mean_score},
          {"seconds", stats.seconds}};
}

json ReregistrationJson(const ReregistrationResult& result) {
  const ImageRegistrationSummary& r = result.registration;
  if (r.num_candidates == 0) return json();
  json info = {{"candidates", r.num_candidates},
               {"registered", r.registered},
               {"failed", r.failed},
               {"observations_added", r.num_observations_added}};
  if (result.adjusted) info["bundle_adjustment"] = result.bundle_adjustment.Report();
  return info;
}

namespace {

// Inputs that would otherwise fail only after matching, when the output
// folder already holds a half-made run: the known-pose model (readable and
// naming the photos) and the learned matcher.
void CheckInputsBeforeWriting(const ReconstructOptions& options, const PipelineConfig& config,
                              const std::vector<ListedImage>& images) {
  if (!options.known_poses.empty()) {
    const Reconstruction known = ReadColmapModel(options.known_poses);
    size_t found = 0;
    for (const ListedImage& image : images) found += known.FindImageWithName(image.name) != nullptr;
    if (found < 2) {
      ThrowError(
          "{}: only {} of its {} images are among the {} photos of {} (do the names "
          "match?)",
          options.known_poses.string(), found, known.Images().size(), images.size(),
          options.image_dir.string());
    }
  }
  const MatcherName matcher = ParseMatcherName(config.matching.matcher);
  if (matcher.kind == MatcherName::Kind::kTorchScript) {
    if (!HaveTorchMatcher()) {
      ThrowError(
          "--matcher {}: this densesfm was built without LibTorch (configure with "
          "-DDENSESFM_WITH_TORCH=ON)",
          config.matching.matcher);
    }
    if (!fs::is_regular_file(matcher.path)) {
      ThrowError("{}: matcher model file does not exist", matcher.path);
    }
  }
}

// One `reconstruct` run: its checked inputs, the output folder and stage
// store, and the summary parts each stage adds.
class ReconstructRun {
 public:
  // Checks every input, then prepares the output folder (nothing is written
  // before the inputs are known to be usable).
  explicit ReconstructRun(const ReconstructOptions& options)
      : options_(options), config_(options.config) {
    config_.Propagate();
    config_.Check();
    // Unknown poses and no given intrinsics: nothing to hold fixed.
    if (config_.fix_intrinsics && config_.initial_sfm.camera.camera_params.empty() &&
        options.known_poses.empty()) {
      ThrowError("--fix-intrinsics needs --camera-params (or --known-poses)");
    }
    CheckStopAfter();
#ifdef _OPENMP
    // Splatting and refinement use OpenMP; --threads applies to them too.
    omp_set_num_threads(config_.matching.num_threads);
#endif
    if (!options.known_poses.empty()) {
      if (!fs::exists(options.known_poses)) {
        ThrowError("{}: known-pose model does not exist", options.known_poses.string());
      }
      CheckColmapModelDir(options.known_poses);
    }
    listing_ = ListInputImages(options.image_dir);
    CheckInputsBeforeWriting(options, config_, listing_.images);
    output_ = fs::absolute(options.output_dir).lexically_normal();
    if (IsInside(output_, options.image_dir)) {
      ThrowError("{}: output folder must not be inside the image folder {}", output_.string(),
                 options.image_dir.string());
    }
    PrepareOutput();
    forecast_ = RunForecast(StageNames());
    RunWork& work = forecast_.work();
    work.images = listing_.images.size();
    work.threads = ResolveThreadCount(config_.matching.num_threads);
    work.splatting_iterations = config_.gaussians.num_iterations;
    work.max_mapping_matches = config_.initial_sfm.mapping.max_total_matches;
    work.max_points = config_.initial_sfm.max_points;
  }

  const PipelineConfig& config() const { return config_; }
  bool StopsAfter(const std::string& stage) const { return options_.stop_after == stage; }

  // With --refine-shard, matches that shard of refinement stage `iteration`
  // unless the stage is finished; true if it did.
  bool RefineTrackShard(int iteration) {
    const Stage stage = store_.Get(RefinedStage(iteration));
    if (!options_.refine_shard || stage.Done()) return false;
    RunRefinementShard(options_, config_, iteration, *options_.refine_shard, store_, model_, stage);
    return true;
  }

  void MatchImages() {
    std::vector<std::string> names;
    for (const ListedImage& image : listing_.images) names.push_back(image.name);
    RunOrReuse(store_.Get(kMatchesStage), [&](const Stage& stage) {
      return RunMatchingStage(options_, config_, names, store_.Matches(), stage);
    });
    ForecastAfter(kMatchesStage);
  }

  void BuildInitialModel() {
    RunOrReuse(store_.Get(kInitialStage), [&](const Stage& stage) {
      return RunInitialStage(options_, config_, listing_.images, store_, stage);
    });
    // Each later stage starts from the bytes of the previous stage folder.
    model_ = store_.ReadModel(kInitialStage);
    errors_.push_back(StageError(kInitialStage));
    histograms_[kInitialStage] = HistogramJson(model_.TrackLengthHistogram());
    ForecastAfter(kInitialStage);
  }

  void ExtendTracks() {
    RunOrReuse(store_.Get(kExtendedStage), [&](const Stage& stage) {
      return RunExtensionStage(options_, config_, &model_, stage);
    });
    model_ = store_.ReadModel(kExtendedStage);
    histograms_[kExtendedStage] = HistogramJson(model_.TrackLengthHistogram());
    json error = StageError(kExtendedStage);
    const json& stats = stages_.back().at("stats");
    if (stats.contains("observations_added")) {
      error["observations_added"] = stats.at("observations_added");
    }
    errors_.push_back(std::move(error));
    ForecastAfter(kExtendedStage);
  }

  void RefineTracks(int iteration) {
    const std::string name = RefinedStage(iteration);
    RunOrReuse(store_.Get(name), [&](const Stage& stage) {
      return RunRefinementStage(options_, config_, iteration, listing_.images, store_, &model_,
                                stage);
    });
    model_ = store_.ReadModel(name);
    const json& stats = stages_.back().at("stats");
    json error = StageError(name);
    for (const char* key : {"ba_initial_mean_reprojection_error_px",
                            "ba_final_mean_reprojection_error_px", "same_observations"}) {
      if (stats.contains(key)) error[key] = stats.at(key);
    }
    errors_.push_back(std::move(error));
    ForecastAfter(name);
  }

  // The final products, each replaced atomically.
  void WriteProducts() {
    histograms_["final"] = HistogramJson(model_.TrackLengthHistogram());
    WriteModelDir(model_, output_ / "sparse", ModelFormat::kBinary);
    WriteTextModel();
    WritePly(output_ / "points.ply", PointCloudFromReconstruction(model_));
    if (!config_.skip_extension) {
      CopyFileAtomically(store_.File(kExtendedStage, "gaussians.ply"), output_ / "gaussians.ply");
    } else {
      RemoveAll(output_ / "gaussians.ply");
    }
    const fs::path colmap_log = store_.File(kInitialStage, "colmap.log");
    if (fs::exists(colmap_log)) CopyFileAtomically(colmap_log, output_ / "logs" / "colmap.log");
  }

  // Writes summary.json and the report; returns the final model and summary.
  ReconstructResult Finish() {
    ReconstructResult result;
    result.summary = Summary();
    WriteFileAtomically(output_ / "summary.json", result.summary.dump(2) + "\n");
#if DENSESFM_HAVE_REPORT
    WriteReport(output_ / "summary.json", model_, output_ / "report.html");
#else
    spdlog::warn("report.html not written: this build has no report module");
#endif
    result.model = std::move(model_);
    return result;
  }

 private:
  // The output folder, the run log, and the recorded inputs a resumed run
  // must match.
  void PrepareOutput() {
    resumed_run_ = PrepareOutputFolder(output_, options_.resume, options_.overwrite);
    CreateDirectories(output_ / "logs");
    run_log_ = std::make_unique<RunLog>(output_ / "logs" / "reconstruct.log");
    spdlog::info("densesfm {} reconstruct: {}", options_.version, options_.command_line);
    for (const std::string& warning : listing_.warnings) spdlog::warn("{}", warning);
    const fs::path stages_dir = output_ / "stages";
    CreateDirectories(stages_dir);
    store_ = StageStore(
        stages_dir, options_.match_store.empty() ? fs::path() : fs::absolute(options_.match_store));
    const json identity = RunIdentity(options_, listing_.images);
    const fs::path identity_file = stages_dir / "inputs.json";
    if (resumed_run_ && fs::exists(identity_file)) {
      const json previous = ReadJsonFile(identity_file);
      if (const auto difference = IdentityDifference(previous, identity)) {
        ThrowError("{}: cannot resume: {}; pass --overwrite to start again", output_.string(),
                   *difference);
      }
    } else {
      WriteFileAtomically(identity_file, identity.dump(2) + "\n");
    }
  }

  // The stages of this run, in order.
  std::vector<std::string> StageNames() const {
    std::vector<std::string> names = {kMatchesStage, kInitialStage};
    if (!config_.skip_extension) names.push_back(kExtendedStage);
    for (int i = 0; i < config_.refinement.num_iterations; ++i) names.push_back(RefinedStage(i));
    return names;
  }

  // --stop-after names a stage this run has (before anything is written).
  void CheckStopAfter() const {
    if (options_.stop_after.empty()) return;
    const std::vector<std::string> names = StageNames();
    if (std::find(names.begin(), names.end(), options_.stop_after) == names.end()) {
      ThrowError("--stop-after '{}': not a stage of this run ({})", options_.stop_after,
                 fmt::join(names, ", "));
    }
  }

  // The model's error and size after a stage, for summary.json's
  // reprojection_error (the report plots it by stage).
  json StageError(const std::string& stage) const {
    return {{"stage", stage},
            {"mean_px", model_.ComputeMeanReprojectionError()},
            {"observations", model_.NumObservations()}};
  }

  // Runs a stage unless an earlier run finished it, and records its stage.json.
  void RunOrReuse(const Stage& stage, const std::function<json(const Stage&)>& run) {
    const bool resumed = stage.Done();
    if (options_.refine_shard && !resumed) {
      ThrowError(
          "{}: --refine-shard needs stage {} finished (run reconstruct --resume "
          "--stop-after {} first)",
          output_.string(), stage.name(), config_.skip_extension ? kInitialStage : kExtendedStage);
    }
    json info;
    if (resumed) {
      spdlog::info("stage {}: finished in a previous run, reused", stage.name());
      info = stage.ReadStageJson();
    } else {
      info = run(stage);
    }
    info["name"] = stage.name();
    info["resumed"] = resumed;
    stages_.push_back(std::move(info));
  }

  // After a stage: what the run now knows of its work, and the log line with
  // the time the remaining stages are expected to take.
  void ForecastAfter(const std::string& stage) {
    const json& info = stages_.back();
    RunWork& work = forecast_.work();
    const json stats = info.value("stats", json::object());
    if (stage == kMatchesStage) {
      work.pairs = stats.value("pairs", size_t{0});
      work.matches = stats.value("matches", size_t{0});
    } else {
      work.points = model_.Points3D().size();
      if (stage != kInitialStage || config_.skip_extension) {
        work.refinement_observations = model_.NumObservations();
      }
    }
    const bool resumed = info.value("resumed", false);
    forecast_.Finished(stage, info.value("wall_seconds", 0.0), resumed);
    const std::string left = forecast_.Describe();
    if (left.empty() || resumed) return;
    spdlog::info("run: {} finished, {} since start; {}", stage,
                 ProgressBar::FormatDuration(SecondsSince(start_)), left);
  }

  // COLMAP's text format splits images.txt at blanks, so a model with an
  // image name holding whitespace exists only in binary (the run must not
  // fail here).
  void WriteTextModel() const {
    std::string spaced_name;
    for (const auto& [id, image] : model_.Images()) {
      if (ContainsWhitespace(image.name)) spaced_name = image.name;
    }
    if (spaced_name.empty()) {
      WriteModelDir(model_, output_ / "sparse-txt", ModelFormat::kText);
    } else {
      spdlog::warn(
          "sparse-txt not written: the COLMAP text format cannot hold image names "
          "with whitespace such as '{}'; sparse/ has the model",
          spaced_name);
      RemoveAll(output_ / "sparse-txt");
    }
  }

  json Summary() const {
    double total_seconds = SecondsSince(start_);
    double peak = PeakRssMegabytes();
    for (const json& s : stages_) {
      if (s.at("resumed").get<bool>()) total_seconds += s.at("wall_seconds").get<double>();
      peak = std::max(peak, s.at("peak_rss_mb").get<double>());
    }
    const size_t num_images = listing_.images.size();
    json summary = {{"version", options_.version},
                    {"command", options_.command_line},
                    {"images", fs::weakly_canonical(options_.image_dir).string()},
                    {"known_poses", !options_.known_poses.empty()},
                    {"resumed", resumed_run_},
                    {"input", {{"images", num_images}, {"warnings", listing_.warnings}}},
                    {"options", PipelineConfigToJson(config_)},
                    {"stages", stages_},
                    {"run_seconds", SecondsSince(start_)},
                    // This run plus the stages reused from earlier runs.
                    {"total_seconds", total_seconds},
                    {"peak_rss_mb", peak},
                    {"model", ModelJson(model_)},
                    {"track_length_histograms", histograms_},
                    {"reprojection_error", errors_}};
    // Each camera's starting focal length and its source, as the initial
    // stage recorded it (unknown poses only).
    for (const json& s : stages_) {
      const json stats = s.value("stats", json::object());
      if (s.at("name") == kInitialStage && stats.contains("cameras")) {
        summary["camera_setup"] = stats.at("cameras");
      }
    }
    AddReportKeys(num_images, &summary);
    return summary;
  }

  // The flat keys the HTML report reads (report/report.h).
  void AddReportKeys(size_t num_images, json* summary) const {
    json& sj = *summary;
    sj["num_images"] = num_images;
    for (const char* key : {"registered_images", "points", "observations", "mean_track_length"}) {
      sj[key] = sj["model"][key];
    }
    sj["track_length_histogram_before_extension"] = histograms_.at(kInitialStage);
    sj["track_length_histogram_after_extension"] = histograms_.contains(kExtendedStage)
                                                       ? histograms_.at(kExtendedStage)
                                                       : histograms_.at(kInitialStage);
    json per_iteration = json::array();
    for (const json& e : errors_) per_iteration.push_back(e["mean_px"]);
    sj["reprojection_error_per_iteration"] = per_iteration;
  }

  const std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  const ReconstructOptions& options_;
  PipelineConfig config_;
  ImageListResult listing_;
  fs::path output_;
  bool resumed_run_ = false;
  std::unique_ptr<RunLog> run_log_;
  StageStore store_{fs::path()};
  Reconstruction model_;
  RunForecast forecast_{{}};
  json stages_ = json::array();
  json errors_ = json::array();
  json histograms_ = json::object();
};

ReconstructResult Stopped(std::string what) {
  ReconstructResult result;
  result.stopped = std::move(what);
  return result;
}

ReconstructResult StoppedAfter(const std::string& stage) {
  return Stopped(fmt::format("stopped after stage {}", stage));
}

}  // namespace

ReconstructResult RunReconstruct(const ReconstructOptions& options) {
  ReconstructRun run(options);
  run.MatchImages();
  if (run.StopsAfter(kMatchesStage)) return StoppedAfter(kMatchesStage);
  run.BuildInitialModel();
  if (run.StopsAfter(kInitialStage)) return StoppedAfter(kInitialStage);
  if (!run.config().skip_extension) {
    run.ExtendTracks();
    if (run.StopsAfter(kExtendedStage)) return StoppedAfter(kExtendedStage);
  }
  for (int i = 0; i < run.config().refinement.num_iterations; ++i) {
    if (run.RefineTrackShard(i)) {
      return Stopped(fmt::format("refined track shard {} of stage {}",
                                 options.refine_shard->ToString(), RefinedStage(i)));
    }
    run.RefineTracks(i);
    if (run.StopsAfter(RefinedStage(i))) return StoppedAfter(RefinedStage(i));
  }
  if (options.refine_shard) return Stopped("every refinement stage is finished");
  run.WriteProducts();
  return run.Finish();
}

}  // namespace densesfm
