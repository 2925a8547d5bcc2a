#include "densesfm/pipeline/pipeline_config.h"

#include <algorithm>
#include <array>
#include <limits>
#include <map>
#include <set>
#include <type_traits>
#include <utility>
#include <vector>

#include <fmt/ranges.h>

#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/threads.h"

namespace densesfm {
namespace {

using nlohmann::json;

// One list of fields per options struct, walked by both the writer and the
// reader, so the JSON names exist in exactly one place.
template <typename Enum, size_t N>
using EnumNames = std::array<std::pair<Enum, const char*>, N>;

constexpr EnumNames<BundleAdjustmentOptions::Loss, 4> kLossNames = {{
    {BundleAdjustmentOptions::Loss::kTrivial, "trivial"},
    {BundleAdjustmentOptions::Loss::kCauchy, "cauchy"},
    {BundleAdjustmentOptions::Loss::kHuber, "huber"},
    {BundleAdjustmentOptions::Loss::kSoftL1, "soft_l1"},
}};
constexpr EnumNames<CameraSetupOptions::Sharing, 3> kSharingNames = {{
    {CameraSetupOptions::Sharing::kPerFolder, "per_folder"},
    {CameraSetupOptions::Sharing::kSingle, "single"},
    {CameraSetupOptions::Sharing::kPerImage, "per_image"},
}};
constexpr EnumNames<FeatureMapType, 3> kFeatureNames = {{
    {FeatureMapType::kIntensityGradient, "intensity_gradient"},
    {FeatureMapType::kLocalJet, "local_jet"},
    {FeatureMapType::kDaisy, "daisy"},
}};

template <typename V>
void Visit(V& v, MatchingOptions& o) {
  v("matcher", o.matcher);
  v("max_image_size", o.max_image_size);
  v("nms_radius", o.nms_radius);
  v("certainty_threshold", o.certainty_threshold);
  v("max_matches_per_pair", o.max_matches_per_pair);
  v("mutual_check_px", o.mutual_check_px);
  v("refine_off_epipolar", o.refine_off_epipolar);
  v("subpixel_max_image_size", o.subpixel_max_image_size);
  v("subpixel_window_radius", o.subpixel_window_radius);
  v("subpixel_min_zncc", o.subpixel_min_zncc);
  v("sift_max_features", o.sift_max_features);
  v("sift_contrast_threshold", o.sift_contrast_threshold);
  v("sift_ratio", o.sift_ratio);
  v("ransac_threshold_px", o.ransac_threshold_px);
  v("min_inliers", o.min_inliers);
  v("min_inlier_ratio", o.min_inlier_ratio);
  v("homography_inlier_share", o.homography_inlier_share);
  v("coarse_seed", o.coarse_seed);
  v("coarse_grid_stride", o.coarse_grid_stride);
  v("coarse_descriptor_size", o.coarse_descriptor_size);
  v("coarse_rotations", o.coarse_rotations);
  v("coarse_ratio", o.coarse_ratio);
  v("coarse_ransac_threshold_px", o.coarse_ransac_threshold_px);
  v("coarse_min_texture", o.coarse_min_texture);
  v("dense_refit_max_inliers", o.dense_refit_max_inliers);
  v("pair_selection", o.pair_selection);
  v("exhaustive_max_images", o.exhaustive_max_images);
  v("pair_top_k", o.pair_top_k);
  v("retrieval_shortlist", o.retrieval_shortlist);
}

template <typename V>
void Visit(V& v, BundleAdjustmentOptions& o) {
  v.Enum("loss", o.loss, kLossNames);
  v("loss_scale", o.loss_scale);
  v("refine_focal_length", o.refine_focal_length);
  v("refine_aspect_ratio", o.refine_aspect_ratio);
  v("refine_principal_point", o.refine_principal_point);
  v("principal_point_prior_px", o.principal_point_prior_px);
  v("refine_extra_params", o.refine_extra_params);
  v("refine_poses", o.refine_poses);
  v("refine_points", o.refine_points);
  v("max_num_iterations", o.max_num_iterations);
  v("function_tolerance", o.function_tolerance);
  v("gradient_tolerance", o.gradient_tolerance);
  v("parameter_tolerance", o.parameter_tolerance);
  v("filter_max_reproj_error", o.filter_max_reproj_error);
  v("min_track_length", o.min_track_length);
  v("max_problem_observations", o.max_problem_observations);
  v("max_split_cost_increase", o.max_split_cost_increase);
  v("dense_schur_max_threads", o.dense_schur_max_threads);
  v("print_progress", o.print_progress);
}

template <typename V>
void Visit(V& v, CameraSetupOptions& o) {
  v("camera_model", o.camera_model);
  v("camera_params", o.camera_params);
  v.Enum("sharing", o.sharing, kSharingNames);
  v("default_focal_factor", o.default_focal_factor);
}

template <typename V>
void Visit(V& v, IncrementalMappingOptions& o) {
  v("quantization_radius", o.quantization_radius);
  v("colmap_verification", o.colmap_verification);
  v("verification_max_error", o.verification_max_error);
  v("verification_max_num_trials", o.verification_max_num_trials);
  v("verification_min_inlier_ratio", o.verification_min_inlier_ratio);
  v("min_num_matches", o.min_num_matches);
  v("max_matches_per_pair", o.max_matches_per_pair);
  v("max_total_matches", o.max_total_matches);
  v("init_max_error", o.init_max_error);
  v("abs_pose_max_error", o.abs_pose_max_error);
  v("filter_max_reproj_error", o.filter_max_reproj_error);
  v("ignore_two_view_tracks", o.ignore_two_view_tracks);
  v("min_model_size", o.min_model_size);
  v("ba_global_ratio", o.ba_global_ratio);
  v("ba_global_max_refinements", o.ba_global_max_refinements);
  v("ba_function_tolerance", o.ba_function_tolerance);
  v("refine_intrinsics", o.refine_intrinsics);
  v("retry_with_fixed_intrinsics", o.retry_with_fixed_intrinsics);
  v("colmap_num_threads", o.colmap_num_threads);
}

template <typename V>
void Visit(V& v, TriangulationOptions& o) {
  v("max_reproj_error", o.max_reproj_error);
  v("min_tri_angle_deg", o.min_tri_angle_deg);
  v("min_track_length", o.min_track_length);
  v("refine", o.refine);
  v("max_exhaustive_track_length", o.max_exhaustive_track_length);
  v("num_sampled_pairs", o.num_sampled_pairs);
}

// The lifting options sit flat among their owner's keys.
template <typename V>
void Visit(V& v, DepthLiftOptions& o) {
  v("neighbour_radius_fraction", o.neighbour_radius_fraction);
  v("min_neighbours", o.min_neighbours);
  v("max_depth_spread", o.max_depth_spread);
}

template <typename V>
void Visit(V& v, ModelMergingOptions& o) {
  v("enabled", o.enabled);
  Visit(v, o.lifting);
  v("max_error_px", o.max_error_px);
  v("max_depth_error", o.max_depth_error);
  v("min_inliers", o.min_inliers);
  v("min_supporting_pairs", o.min_supporting_pairs);
  v("ransac_iterations", o.ransac_iterations);
  v("max_pairs", o.max_pairs);
  v("max_partners", o.max_partners);
}

template <typename V>
void Visit(V& v, InitialSfmOptions& o) {
  v.Nested("camera", o.camera);
  v.Nested("mapping", o.mapping);
  v.Nested("triangulation", o.triangulation);
  v.Nested("ba", o.ba);
  v("max_points", o.max_points);
  v("ba_rounds", o.ba_rounds);
  v("fix_intrinsics", o.fix_intrinsics);
  v("refine_intrinsics_known", o.refine_intrinsics_known);
  v("extract_colors", o.extract_colors);
  v.Nested("model_merging", o.merging);
}

template <typename V>
void Visit(V& v, GaussianTrainerOptions& o) {
  v("num_iterations", o.num_iterations);
  v("resolution_scale", o.resolution_scale);
  v("max_image_size", o.max_image_size);
  v("max_sh_degree", o.max_sh_degree);
  v("sh_degree_interval", o.sh_degree_interval);
  v("lambda_dssim", o.lambda_dssim);
  v("position_lr_init", o.position_lr_init);
  v("position_lr_final", o.position_lr_final);
  v("position_lr_max_steps", o.position_lr_max_steps);
  v("sh_dc_lr", o.sh_dc_lr);
  v("sh_rest_lr", o.sh_rest_lr);
  v("opacity_lr", o.opacity_lr);
  v("scaling_lr", o.scaling_lr);
  v("rotation_lr", o.rotation_lr);
  v("adam_beta1", o.adam_beta1);
  v("adam_beta2", o.adam_beta2);
  v("adam_epsilon", o.adam_epsilon);
  v("init_opacity", o.init_opacity);
  v("densify_from", o.densify_from);
  v("densify_until", o.densify_until);
  v("densify_interval", o.densify_interval);
  v("densify_grad_threshold", o.densify_grad_threshold);
  v("percent_dense", o.percent_dense);
  v("split_knn_threshold", o.split_knn_threshold);
  v("proximity_unpooling", o.proximity_unpooling);
  v("proximity_until", o.proximity_until);
  v("proximity_dist_threshold", o.proximity_dist_threshold);
  v("proximity_scale_threshold", o.proximity_scale_threshold);
  v("proximity_literal_pairing", o.proximity_literal_pairing);
  v("prune_opacity", o.prune_opacity);
  v("prune_from", o.prune_from);
  v("opacity_reset_start", o.opacity_reset_start);
  v("opacity_reset_interval", o.opacity_reset_interval);
  v("opacity_reset_value", o.opacity_reset_value);
  v("max_gaussians", o.max_gaussians);
  v("white_background", o.white_background);
  v("deterministic", o.deterministic);
}

template <typename V>
void Visit(V& v, VisibilityOptions& o) {
  v("threshold", o.threshold);
  v("stop_transmittance", o.stop_transmittance);
  v("occluder_depth_margin", o.occluder_depth_margin);
  v("min_sigma_px", o.min_sigma_px);
}

template <typename V>
void Visit(V& v, TrackExtensionOptions& o) {
  v.Nested("visibility", o.visibility);
  v("max_sampson_error_px", o.max_sampson_error_px);
  v("max_track_length", o.max_track_length);
}

template <typename V>
void Visit(V& v, KernelMatcherOptions& o) {
  v("search_window", o.search_window);
  v("reference_window", o.reference_window);
  v("num_anchors", o.num_anchors);
  v("query_stride", o.query_stride);
  v("fine_window", o.fine_window);
  v("fine_anchors", o.fine_anchors);
  v("kernel_temperature", o.kernel_temperature);
  v("gp_noise", o.gp_noise);
  v("encoding_sigma", o.encoding_sigma);
  v("anchor_floor", o.anchor_floor);
}

template <typename V>
void Visit(V& v, FeatureMapOptions& o) {
  v.Enum("type", o.type, kFeatureNames);
  v("base_sigma", o.base_sigma);
  v("center_channels", o.center_channels);
  v("max_image_size", o.max_image_size);
}

template <typename V>
void Visit(V& v, TrackRefinementOptions& o) {
  v.Nested("matcher", o.matcher);
  v.Nested("features", o.features);
  v("max_bag_size", o.max_bag_size);
  v("min_confidence", o.min_confidence);
  v("max_distance_to_projection_px", o.max_distance_to_projection_px);
  v("max_track_inconsistency_px", o.max_track_inconsistency_px);
}

template <typename V>
void Visit(V& v, PhotometricPolishOptions& o) {
  v("max_image_size", o.max_image_size);
  v("window_radius", o.alignment.window_radius);
  v("min_zncc", o.alignment.min_zncc);
  v("min_eigen_ratio", o.alignment.min_eigen_ratio);
  v("max_shift_px", o.max_shift_px);
  v("num_neighbours", o.num_neighbours);
  v("neighbour_radius_px", o.neighbour_radius_px);
  v("min_neighbours", o.min_neighbours);
  v("max_affine_residual_px", o.max_affine_residual_px);
}

template <typename V>
void Visit(V& v, RayRefinementOptions& o) {
  v("patch_radius", o.patch_radius);
  v("search_range_px", o.search_range_px);
  v("coarse_step_px", o.coarse_step_px);
  v("min_score", o.min_score);
  v("min_peak_margin", o.min_peak_margin);
  v("rival_separation_px", o.rival_separation_px);
  v("min_view_zncc", o.min_view_zncc);
  v("min_patch_std", o.min_patch_std);
  v("num_normal_neighbours", o.num_normal_neighbours);
  v("delete_inconsistent", o.delete_inconsistent);
  v("delete_flat", o.delete_flat);
  v("project_keypoints", o.project_keypoints);
  v("measure_keypoints", o.measure_keypoints);
  v("min_measure_gain", o.min_measure_gain);
  v("min_measure_move_px", o.min_measure_move_px);
  v("measure_blend", o.measure_blend);
  v("measure_range_px", o.measure_range_px);
  v("measure_step_px", o.measure_step_px);
  v("max_image_size", o.max_image_size);
}

template <typename V>
void Visit(V& v, IterativeRefinementOptions& o) {
  v.Nested("track_refinement", o.refinement);
  v("photometric_polish", o.photometric_polish);
  v.Nested("polish", o.polish);
  v("ray_refinement", o.ray_refinement);
  v.Nested("ray", o.ray);
  v("num_iterations", o.num_iterations);
  v("search_windows", o.search_windows);
  v("reference_windows", o.reference_windows);
  v("filter_max_reproj_errors", o.filter_max_reproj_errors);
  v("refine_tracks", o.refine_tracks);
  v("keep_matched_keypoints", o.keep_matched_keypoints);
  v("run_bundle_adjustment", o.run_bundle_adjustment);
  v("retriangulate", o.retriangulate);
  v("max_refiner_rounds", o.max_refiner_rounds);
  v("refiner_stop_ratio", o.refiner_stop_ratio);
  v("min_mean_movement_px", o.min_mean_movement_px);
  v.Nested("bundle_adjustment", o.bundle_adjustment);
}

template <typename V>
void Visit(V& v, ImageRegistrationOptions& o) {
  v("max_error_px", o.max_error_px);
  v("min_num_inliers", o.min_num_inliers);
  v("min_inlier_ratio", o.min_inlier_ratio);
  v("max_keypoint_distance_px", o.max_keypoint_distance_px);
  v("max_observation_error_px", o.max_observation_error_px);
  v("ransac_iterations", o.ransac_iterations);
  v("ransac_confidence", o.ransac_confidence);
}

template <typename V>
void Visit(V& v, ReregistrationOptions& o) {
  Visit(v, o.registration);
  v("photometric_check", o.photometric_check);
  v("min_photometric_correlation", o.min_photometric_correlation);
  v("min_photometric_contrast", o.min_photometric_contrast);
}

template <typename V>
void Visit(V& v, SparseRescueOptions& o) {
  Visit(v, o.lifting);
  v("max_error_px", o.max_error_px);
  v("max_observation_error_px", o.max_observation_error_px);
  v("min_num_inliers", o.min_num_inliers);
  v("min_inlier_ratio", o.min_inlier_ratio);
  v("min_photometric_inliers", o.min_photometric_inliers);
  v("min_photometric_inlier_ratio", o.min_photometric_inlier_ratio);
  v("min_photometric_correlation", o.min_photometric_correlation);
  v("min_photometric_contrast", o.min_photometric_contrast);
  v("ransac_iterations", o.ransac_iterations);
}

template <typename V>
void Visit(V& v, PoseGuidedMatchingOptions& o) {
  v("enabled", o.enabled);
  v("min_shared_fraction", o.min_shared_fraction);
  v("min_shared_points", o.min_shared_points);
  v("max_ray_angle_deg", o.max_ray_angle_deg);
  v("max_points_per_image", o.max_points_per_image);
  v("max_partners_per_image", o.max_partners_per_image);
  v("ba_rounds", o.ba_rounds);
}

template <typename V>
void Visit(V& v, PipelineConfig& o) {
  v("threads", o.num_threads);
  v("seed", o.seed);
  v("skip_extension", o.skip_extension);
  v("fix_intrinsics", o.fix_intrinsics);
  v.Nested("matching", o.matching);
  v.Nested("initial_sfm", o.initial_sfm);
  v("rescue_images", o.rescue_images);
  v.Nested("rescue", o.rescue);
  v.Nested("pose_guided_matching", o.pose_guided);
  v.Nested("gaussians", o.gaussians);
  v.Nested("extension", o.extension);
  v.Nested("refinement", o.refinement);
  v("reregister_images", o.reregister_images);
  v.Nested("reregistration", o.reregistration);
}

class JsonWriter {
 public:
  explicit JsonWriter(json* node) : node_(node) {}
  template <typename T>
  void operator()(const char* name, T& value) {
    (*node_)[name] = value;
  }
  template <typename E, size_t N>
  void Enum(const char* name, E& value, const EnumNames<E, N>& names) {
    for (const auto& [e, text] : names) {
      if (e == value) (*node_)[name] = text;
    }
  }
  template <typename T>
  void Nested(const char* name, T& value) {
    json child = json::object();
    JsonWriter writer(&child);
    Visit(writer, value);
    (*node_)[name] = std::move(child);
  }

 private:
  json* node_;
};

class JsonReader {
 public:
  JsonReader(const json& node, std::string source, std::string prefix)
      : node_(node), source_(std::move(source)), prefix_(std::move(prefix)) {
    if (!node_.is_object()) {
      ThrowError("{}: option '{}' must be a JSON object", source_, Key(""));
    }
  }

  template <typename T>
  void operator()(const char* name, T& value) {
    const json* item = Take(name);
    if (item != nullptr) Read(*item, Key(name), &value);
  }
  template <typename E, size_t N>
  void Enum(const char* name, E& value, const EnumNames<E, N>& names) {
    const json* item = Take(name);
    if (item == nullptr) return;
    std::string allowed;
    for (const auto& [e, text] : names) {
      if (item->is_string() && item->get<std::string>() == text) {
        value = e;
        return;
      }
      allowed += allowed.empty() ? text : std::string(", ") + text;
    }
    ThrowError("{}: option '{}' must be one of {}", source_, Key(name), allowed);
  }
  template <typename T>
  void Nested(const char* name, T& value) {
    const json* item = Take(name);
    if (item == nullptr) return;
    JsonReader reader(*item, source_, Key(name));
    Visit(reader, value);
    reader.CheckAllUsed();
  }
  void CheckAllUsed() const {
    for (const auto& [key, unused] : node_.items()) {
      if (used_.count(key) == 0) ThrowError("{}: unknown option '{}'", source_, Key(key));
    }
  }

 private:
  std::string Key(const std::string& name) const {
    if (prefix_.empty()) return name;
    return name.empty() ? prefix_ : prefix_ + "." + name;
  }
  const json* Take(const char* name) {
    used_.insert(name);
    const auto it = node_.find(name);
    return it == node_.end() ? nullptr : &*it;
  }
  [[noreturn]] void Wrong(const std::string& key, const char* expected) const {
    ThrowError("{}: option '{}' must be {}", source_, key, expected);
  }
  void Read(const json& j, const std::string& key, bool* out) const {
    if (!j.is_boolean()) Wrong(key, "true or false");
    *out = j.get<bool>();
  }
  void Read(const json& j, const std::string& key, std::string* out) const {
    if (!j.is_string()) Wrong(key, "a string");
    *out = j.get<std::string>();
  }
  void Read(const json& j, const std::string& key, double* out) const {
    if (!j.is_number()) Wrong(key, "a number");
    *out = j.get<double>();
  }
  template <typename T>
  requires std::is_integral_v<T>
  void Read(const json& j, const std::string& key, T* out) const {
    if (!j.is_number_integer()) Wrong(key, "an integer");
    if constexpr (std::is_unsigned_v<T>) {
      if (!j.is_number_unsigned()) Wrong(key, "a non-negative integer");
      *out = static_cast<T>(j.get<uint64_t>());
    } else {
      const int64_t v = j.get<int64_t>();
      if (v < std::numeric_limits<T>::min() || v > std::numeric_limits<T>::max()) {
        Wrong(key, "an integer in range");
      }
      *out = static_cast<T>(v);
    }
  }
  template <typename T>
  void Read(const json& j, const std::string& key, std::vector<T>* out) const {
    if (!j.is_array()) Wrong(key, "an array");
    std::vector<T> values(j.size());
    for (size_t i = 0; i < j.size(); ++i)
      Read(j[i], key + "[" + std::to_string(i) + "]", &values[i]);
    *out = std::move(values);
  }

  const json& node_;
  std::string source_;
  std::string prefix_;
  std::set<std::string> used_;
};

}  // namespace

void PipelineConfig::Propagate() {
  const int threads = ResolveThreadCount(num_threads);
  matching.num_threads = threads;
  initial_sfm.num_threads = threads;
  initial_sfm.mapping.num_threads = threads;
  initial_sfm.ba.num_threads = threads;
  initial_sfm.matching_max_image_size = matching.max_image_size;
  refinement.refinement.num_threads = threads;
  refinement.polish.num_threads = threads;
  refinement.ray.num_threads = threads;
  refinement.bundle_adjustment.num_threads = threads;
  gaussians.seed = seed;
  if (fix_intrinsics) {
    // Unknown-pose mode needs given parameters to hold (the caller checks
    // that there are some); known-pose mode keeps the model's.
    if (!initial_sfm.camera.camera_params.empty()) initial_sfm.fix_intrinsics = true;
    initial_sfm.refine_intrinsics_known = false;
    // Also the bundle adjustment after re-registration, which uses these.
    refinement.bundle_adjustment.FixIntrinsics();
  }
}

void PipelineConfig::Check() const {
  DENSESFM_CHECK_OPTION("pipeline", num_threads == -1 || num_threads >= 1);
  PipelineConfig copy = *this;
  copy.Propagate();
  copy.matching.Check();
  copy.initial_sfm.Check();
  copy.gaussians.Check();
  copy.extension.Check();
  copy.refinement.Check();
  copy.reregistration.Check();
  copy.rescue.Check();
  copy.pose_guided.Check();
}

nlohmann::json PipelineConfigToJson(const PipelineConfig& config) {
  PipelineConfig copy = config;
  json root = json::object();
  JsonWriter writer(&root);
  Visit(writer, copy);
  return root;
}

void ApplyPipelineConfigJson(const nlohmann::json& json, const std::string& source,
                             PipelineConfig* config) {
  JsonReader reader(json, source, "");
  Visit(reader, *config);
  reader.CheckAllUsed();
}

namespace {

// Each preset as the JSON a --config file would hold.
const std::map<std::string, std::string>& PipelinePresets() {
  static const std::map<std::string, std::string> presets = {
      // Half the Gaussian-splatting schedule and one refinement iteration
      // (docs/BENCHMARKS.md, "Presets"): 3-28 % less wall time for up to 8
      // AUC@1 on the weakly textured scenes.
      {"fast", R"({"gaussians": {"num_iterations": 100, "position_lr_max_steps": 100,
                                 "sh_degree_interval": 25, "densify_from": 25,
                                 "densify_until": 85, "densify_interval": 10,
                                 "proximity_until": 85, "opacity_reset_start": 51},
                   "refinement": {"num_iterations": 1}})"},
      // Supplementary §B.1's Gaussian-splatting schedule and the kernelized
      // track refinement of §3.3.
      {"paper", R"({"gaussians": {"num_iterations": 6000, "position_lr_max_steps": 6000,
                                  "sh_degree_interval": 500, "densify_from": 1500,
                                  "densify_until": 5000, "densify_interval": 500,
                                  "proximity_until": 5000, "opacity_reset_start": 2001},
                    "refinement": {"refine_tracks": true, "ray_refinement": false,
                                   "bundle_adjustment": {"loss_scale": 1.0}}})"},
  };
  return presets;
}

}  // namespace

std::vector<std::string> PipelinePresetNames() {
  std::vector<std::string> names;
  for (const auto& [name, text] : PipelinePresets()) names.push_back(name);
  return names;
}

void ApplyPipelinePreset(const std::string& name, PipelineConfig* config) {
  const auto it = PipelinePresets().find(name);
  if (it == PipelinePresets().end()) {
    ThrowError("--preset '{}': unknown (known: {})", name, fmt::join(PipelinePresetNames(), ", "));
  }
  ApplyPipelineConfigJson(json::parse(it->second), "preset " + name, config);
}

void ApplyPipelineConfigFile(const std::filesystem::path& path, PipelineConfig* config) {
  const std::string text = ReadFileToString(path);
  json parsed;
  // JSON allows a key twice and keeps the last; in a config file that is a
  // mistake (two edits of one option), so it is refused.
  std::vector<std::set<std::string>> keys_per_object;
  std::string duplicate_key;
  const json::parser_callback_t check_keys = [&](int /*depth*/, json::parse_event_t event,
                                                 json& value) {
    if (event == json::parse_event_t::object_start) keys_per_object.emplace_back();
    if (event == json::parse_event_t::object_end && !keys_per_object.empty()) {
      keys_per_object.pop_back();
    }
    if (event == json::parse_event_t::key && !keys_per_object.empty() &&
        !keys_per_object.back().insert(value.get<std::string>()).second && duplicate_key.empty()) {
      duplicate_key = value.get<std::string>();
    }
    return true;
  };
  try {
    parsed = json::parse(text, check_keys);
  } catch (const json::exception& e) {
    // parse_error, or out_of_range for a number that overflows a double (found
    // by fuzz_pipeline_config). nlohmann reports "[json.exception.parse_error.101] parse error at
    // line L, column C: ...".
    std::string what = e.what();
    const size_t pos = what.find("] ");
    ThrowError("{}: invalid JSON: {}", path.string(),
               pos == std::string::npos ? what : what.substr(pos + 2));
  }
  if (!duplicate_key.empty()) {
    ThrowError("{}: key '{}' appears twice in one object", path.string(), duplicate_key);
  }
  // Not Check()ed here: a file may rely on command-line options applied
  // after it (fix_intrinsics with --camera-params); the caller checks the
  // result.
  ApplyPipelineConfigJson(parsed, path.string(), config);
}

}  // namespace densesfm
