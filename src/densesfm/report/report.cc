#include "densesfm/report/report.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "densesfm/report/report_assets.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

using nlohmann::json;

std::string Base64(const void* data, size_t size) {
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  const auto* bytes = static_cast<const unsigned char*>(data);
  std::string out;
  out.reserve((size + 2) / 3 * 4);
  for (size_t i = 0; i < size; i += 3) {
    const uint32_t b0 = bytes[i];
    const uint32_t b1 = i + 1 < size ? bytes[i + 1] : 0;
    const uint32_t b2 = i + 2 < size ? bytes[i + 2] : 0;
    const uint32_t triple = (b0 << 16) | (b1 << 8) | b2;
    out.push_back(kAlphabet[(triple >> 18) & 63]);
    out.push_back(kAlphabet[(triple >> 12) & 63]);
    out.push_back(i + 1 < size ? kAlphabet[(triple >> 6) & 63] : '=');
    out.push_back(i + 2 < size ? kAlphabet[triple & 63] : '=');
  }
  return out;
}

// The page decodes these as little-endian Float32Arrays.
std::string Base64Floats(const std::vector<float>& values) {
  return Base64(values.data(), values.size() * sizeof(float));
}

// ---- summary.json: every key optional, a present key must have its type. ----

class SummaryReader {
 public:
  explicit SummaryReader(const std::filesystem::path& path) : name_(path.string()) {
    if (path.empty()) return;
    const std::string text = ReadFileToString(path);
    try {
      raw_ = json::parse(text);
    } catch (const json::exception& e) {  // parse_error, out_of_range (overflow)
      ThrowError("{}: not valid JSON ({})", name_, e.what());
    }
    if (!raw_.is_object()) ThrowError("{}: expected a JSON object at the top level", name_);
  }

  // The known keys, type-checked, for the page.
  json Normalized() const {
    json out = json::object();
    if (raw_.is_null()) return out;
    if (const json* v = Find("version")) {
      if (!v->is_string() && !v->is_number()) Fail("version", "a string");
      out["version"] = v->is_string() ? v->get<std::string>() : v->dump();
    }
    for (const char* key :
         {"registered_images", "num_images", "points", "observations", "mean_track_length"}) {
      if (const json* v = Find(key)) {
        if (!v->is_number()) Fail(key, "a number");
        out[key] = *v;
      }
    }
    if (const json* v = Find("stages")) out["stages"] = Stages(*v);
    for (const char* key :
         {"track_length_histogram_before_extension", "track_length_histogram_after_extension"}) {
      if (const json* v = Find(key)) out[key] = Histogram(key, *v);
    }
    if (const json* v = Find("reprojection_error_per_iteration")) {
      if (!v->is_array()) Fail("reprojection_error_per_iteration", "an array of numbers");
      for (const json& e : *v) {
        // null stands for a non-finite value (nlohmann writes NaN as null).
        if (!e.is_number() && !e.is_null()) {
          Fail("reprojection_error_per_iteration", "an array of numbers");
        }
      }
      out["reprojection_error_per_iteration"] = *v;
    }
    if (const json* v = Find("reprojection_error")) out["reprojection_error"] = StageErrors(*v);
    if (const json* v = Find("camera_setup")) out["camera_setup"] = CameraSetup(*v);
    if (const json* v = Find("options")) {
      if (!v->is_object()) Fail("options", "an object");
      out["options"] = *v;
    }
    return out;
  }

 private:
  const json* Find(const char* key) const {
    const auto it = raw_.find(key);
    if (it == raw_.end() || it->is_null()) return nullptr;
    return &*it;
  }
  [[noreturn]] void Fail(const std::string& key, const char* expected) const {
    ThrowError("{}: key '{}' must be {}", name_, key, expected);
  }

  // entry(object, its key, its index) for each object of the array at `key`.
  template <typename Entry>
  json EachObject(const char* key, const json& array, const Entry& entry) const {
    if (!array.is_array()) Fail(key, "an array of objects");
    json out = json::array();
    for (size_t i = 0; i < array.size(); ++i) {
      const std::string item_key = std::string(key) + "[" + std::to_string(i) + "]";
      if (!array[i].is_object()) Fail(item_key, "an object");
      out.push_back(entry(array[i], item_key, i));
    }
    return out;
  }

  json Stages(const json& stages) const {
    return EachObject("stages", stages, [this](const json& s, const std::string& key, size_t i) {
      json stage = json::object();
      if (s.contains("name") && !s["name"].is_null()) {
        if (!s["name"].is_string()) Fail(key + ".name", "a string");
        stage["name"] = s["name"];
      } else {
        stage["name"] = "stage " + std::to_string(i + 1);
      }
      for (const char* field : {"wall_seconds", "cpu_seconds", "peak_rss_mb"}) {
        if (s.contains(field) && !s[field].is_null()) {
          if (!s[field].is_number()) Fail(key + "." + field, "a number");
          stage[field] = s[field];
        }
      }
      return stage;
    });
  }

  // Per stage: its name, the model's mean error and observations, the
  // observations the stage added, and the error of the observations it kept
  // before and after the stage.
  json StageErrors(const json& entries) const {
    return EachObject(
        "reprojection_error", entries, [this](const json& e, const std::string& key, size_t) {
          json entry = json::object();
          if (!e.contains("stage") || !e["stage"].is_string()) Fail(key + ".stage", "a string");
          entry["stage"] = e["stage"];
          for (const char* field : {"mean_px", "observations", "observations_added"}) {
            entry[field] = OptionalNumber(e, field, key);
          }
          if (e.contains("same_observations") && !e["same_observations"].is_null()) {
            const json& same = e["same_observations"];
            const std::string same_key = key + ".same_observations";
            if (!same.is_object()) Fail(same_key, "an object");
            entry["same_observations"] = {
                {"count", OptionalNumber(same, "count", same_key)},
                {"before_px", OptionalNumber(same, "before_px", same_key)},
                {"after_px", OptionalNumber(same, "after_px", same_key)}};
          }
          return entry;
        });
  }

  // Per camera: its size, images and starting focal length with its source
  // (and, from EXIF, the photo and device it was read from).
  json CameraSetup(const json& cameras) const {
    return EachObject(
        "camera_setup", cameras, [this](const json& c, const std::string& key, size_t) {
          json camera = json::object();
          for (const char* field : {"camera_id", "width", "height", "images", "focal_px"}) {
            camera[field] = OptionalNumber(c, field, key);
          }
          for (const char* field : {"focal_source", "exif_image", "exif_make", "exif_model"}) {
            if (!c.contains(field) || c[field].is_null()) continue;
            if (!c[field].is_string()) Fail(key + "." + field, "a string");
            camera[field] = c[field];
          }
          return camera;
        });
  }

  // object[field] if it is a number, null if absent (or null: a non-finite value).
  json OptionalNumber(const json& object, const char* field, const std::string& key) const {
    if (!object.contains(field) || object[field].is_null()) return nullptr;
    if (!object[field].is_number()) Fail(key + "." + field, "a number");
    return object[field];
  }

  // {"2": 10, "3": 4} -> [[2, 10], [3, 4]] sorted by length.
  json Histogram(const std::string& key, const json& histogram) const {
    if (!histogram.is_object()) Fail(key, "an object of track length -> count");
    std::vector<std::pair<long long, double>> bins;
    for (const auto& [length, count] : histogram.items()) {
      char* end = nullptr;
      const long long value = std::strtoll(length.c_str(), &end, 10);
      if (length.empty() || *end != '\0' || value < 0) {
        Fail(key + "." + length, "keyed by a non-negative integer track length");
      }
      if (!count.is_number()) Fail(key + "." + length, "a number");
      bins.emplace_back(value, count.get<double>());
    }
    std::sort(bins.begin(), bins.end());
    json out = json::array();
    for (const auto& [length, count] : bins) out.push_back({length, count});
    return out;
  }

  std::string name_;
  json raw_;
};

// ---- model -> page data ----

// Median per axis: robust to the far-away outliers SfM models often have.
Eigen::Vector3d RobustCentre(std::vector<Eigen::Vector3d> xyz) {
  if (xyz.empty()) return Eigen::Vector3d::Zero();
  Eigen::Vector3d centre;
  for (int axis = 0; axis < 3; ++axis) {
    std::vector<double> values(xyz.size());
    for (size_t i = 0; i < xyz.size(); ++i) values[i] = xyz[i][axis];
    std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
    centre[axis] = values[values.size() / 2];
  }
  return centre;
}

double Percentile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  const size_t k = std::min(values.size() - 1, static_cast<size_t>(q * values.size()));
  std::nth_element(values.begin(), values.begin() + k, values.end());
  return values[k];
}

// Uniform subsample in id order: deterministic, and exactly max_points picks.
void SubsamplePoints(const Reconstruction& model, size_t max_points,
                     std::vector<Eigen::Vector3d>* xyz, std::vector<Vector3ub>* rgb) {
  const size_t total = model.Points3D().size();
  const size_t shown = std::min(total, max_points);
  xyz->reserve(shown);
  rgb->reserve(shown);
  size_t index = 0;
  for (const auto& [id, point] : model.Points3D()) {
    const uint64_t before = static_cast<uint64_t>(index) * shown / total;
    const uint64_t after = static_cast<uint64_t>(index + 1) * shown / total;
    ++index;
    if (after == before || !point.xyz.allFinite()) continue;
    xyz->push_back(point.xyz);
    rgb->push_back(point.color);
  }
}

// Frustum depth: a fraction of the camera spacing, so neighbouring frustums
// stay apart, bounded by the scene size.
double FrustumDepth(const std::vector<Eigen::Vector3d>& centres, double radius) {
  std::vector<double> spacing;
  for (size_t i = 0; i < centres.size(); ++i) {
    double nearest = std::numeric_limits<double>::infinity();
    for (size_t j = 0; j < centres.size(); ++j) {
      if (j != i) nearest = std::min(nearest, (centres[i] - centres[j]).norm());
    }
    if (std::isfinite(nearest) && nearest > 0.0) spacing.push_back(nearest);
  }
  double depth = 0.1 * radius;
  if (!spacing.empty()) {
    depth = std::clamp(0.8 * Percentile(spacing, 0.5), 0.02 * radius, 0.1 * radius);
  }
  return depth;
}

// Line segments of one camera (relative to `centre`): 4 from the centre to
// the image corners, the image rectangle, and a triangle on the top edge that
// shows which way is up. False (nothing appended) when any is not finite.
bool AppendFrustum(const Image& image, const Camera& camera, double depth,
                   const Eigen::Vector3d& centre, std::vector<float>* frustums) {
  const Rigid3d world_from_cam = image.cam_from_world.Inverse();
  double w = static_cast<double>(camera.width);
  double h = static_cast<double>(camera.height);
  if (!(w > 0.0 && h > 0.0)) {
    w = 2.0 * camera.PrincipalPointX();
    h = 2.0 * camera.PrincipalPointY();
  }
  const Eigen::Matrix3d k_inv = camera.CalibrationMatrix().inverse();
  const auto to_world = [&](double x, double y, double z) {
    const Eigen::Vector3d ray = k_inv * Eigen::Vector3d(x, y, 1.0);
    return Eigen::Vector3d(world_from_cam * (ray / ray.z() * z));
  };
  const Eigen::Vector3d c = world_from_cam.translation;
  const std::array<Eigen::Vector3d, 4> corners = {to_world(0, 0, depth), to_world(w, 0, depth),
                                                  to_world(w, h, depth), to_world(0, h, depth)};
  const Eigen::Vector3d apex = to_world(0.5 * w, -0.25 * h, depth);
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> segments;
  for (int i = 0; i < 4; ++i) {
    segments.emplace_back(c, corners[i]);
    segments.emplace_back(corners[i], corners[(i + 1) % 4]);
  }
  segments.emplace_back(corners[0], apex);
  segments.emplace_back(apex, corners[1]);
  bool finite = true;
  for (const auto& [a, b] : segments) finite = finite && a.allFinite() && b.allFinite();
  if (!finite) return false;
  for (const auto& [a, b] : segments) {
    for (const Eigen::Vector3d* p : {&a, &b}) {
      for (int k = 0; k < 3; ++k) frustums->push_back(static_cast<float>((*p)[k] - centre[k]));
    }
  }
  return true;
}

json ModelStatsJson(const Reconstruction& model) {
  json histogram = json::array();
  for (const auto& [length, count] : model.TrackLengthHistogram()) {
    histogram.push_back({length, count});
  }
  return {{"registered_images", model.Images().size()},
          {"cameras", model.Cameras().size()},
          {"points", model.Points3D().size()},
          {"observations", model.NumObservations()},
          {"mean_track_length", model.MeanTrackLength()},
          {"mean_reprojection_error", model.ComputeMeanReprojectionError()},
          {"track_length_histogram", std::move(histogram)}};
}

json ModelData(const Reconstruction& model, const ReportOptions& options) {
  json data = json::object();
  std::vector<Eigen::Vector3d> xyz;
  std::vector<Vector3ub> rgb;
  SubsamplePoints(model, options.max_points, &xyz, &rgb);
  std::vector<Eigen::Vector3d> centres;
  for (const auto& [id, image] : model.Images()) centres.push_back(image.ProjectionCenter());

  // Float32 in the browser: send coordinates relative to a centre.
  const Eigen::Vector3d centre = RobustCentre(xyz.empty() ? centres : xyz);
  std::vector<double> distances;
  for (const auto* set : {&xyz, &centres}) {
    for (const Eigen::Vector3d& p : *set) {
      if (p.allFinite()) distances.push_back((p - centre).norm());
    }
  }
  double radius = Percentile(distances, 0.9);
  if (!(radius > 0.0) || !std::isfinite(radius)) radius = 1.0;

  std::vector<float> positions;
  positions.reserve(xyz.size() * 3);
  std::vector<uint8_t> colors;
  colors.reserve(rgb.size() * 3);
  bool has_colors = false;
  for (size_t i = 0; i < xyz.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      positions.push_back(static_cast<float>(xyz[i][k] - centre[k]));
      colors.push_back(rgb[i][k]);
      has_colors = has_colors || rgb[i][k] != 0;
    }
  }

  const double depth = FrustumDepth(centres, radius);
  std::vector<float> frustums;
  Eigen::Vector3d up_sum = Eigen::Vector3d::Zero();
  json images = json::array();
  for (const auto& [id, image] : model.Images()) {
    if (AppendFrustum(image, model.CameraOf(image), depth, centre, &frustums)) {
      // Image y points down, so the camera's -y is its up direction.
      up_sum += image.cam_from_world.rotation.inverse() * -Eigen::Vector3d::UnitY();
    }
    images.push_back({{"id", id},
                      {"name", image.name},
                      {"camera_id", image.camera_id},
                      {"keypoints", image.points2D.size()},
                      {"observations", image.NumPoints3D()}});
  }
  const Eigen::Vector3d up =
      up_sum.norm() > 1e-9 ? Eigen::Vector3d(up_sum.normalized()) : Eigen::Vector3d::UnitY();
  Eigen::Vector3d view_from = Eigen::Vector3d::Zero();
  if (!centres.empty()) {
    for (const Eigen::Vector3d& p : centres) view_from += p - centre;
    view_from /= static_cast<double>(centres.size());
  }

  data["images"] = std::move(images);
  data["points_total"] = model.Points3D().size();
  data["points_shown"] = xyz.size();
  data["positions"] = Base64Floats(positions);
  data["colors"] = Base64(colors.data(), colors.size());
  data["has_colors"] = has_colors;
  data["frustums"] = Base64Floats(frustums);
  data["radius"] = radius;
  data["up"] = {up.x(), up.y(), up.z()};
  // Mean camera position (relative to the centre): the initial viewpoint.
  data["view_from"] = {view_from.x(), view_from.y(), view_from.z()};
  data["centre"] = {centre.x(), centre.y(), centre.z()};
  std::vector<double> camera_distances;
  for (const Eigen::Vector3d& p : centres) camera_distances.push_back((p - centre).norm());
  // So the initial view can take in the cameras too.
  data["camera_radius"] = Percentile(camera_distances, 0.9);
  data["stats"] = ModelStatsJson(model);
  return data;
}

// JSON inside <script>: '<' only occurs in strings, where \u003c is the same
// character, so no "</script>" or "<!--" can end the block early.
std::string EscapeForScript(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    if (c == '<') {
      out += "\\u003c";
    } else {
      out.push_back(c);
    }
  }
  return out;
}

std::string EscapeHtml(std::string_view text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out.push_back(c);
    }
  }
  return out;
}

}  // namespace

void ReportOptions::Check() const { DENSESFM_CHECK_OPTION("report", max_points > 0); }

std::string RenderReportHtml(const std::filesystem::path& summary_json, const Reconstruction& model,
                             const ReportOptions& options) {
  options.Check();
  json data = ModelData(model, options);
  data["summary"] = SummaryReader(summary_json).Normalized();
  data["title"] = options.title;
  data["three_version"] = DENSESFM_THREE_VERSION;
  // ensure_ascii: the page stays valid whatever bytes image names contain;
  // replace: invalid UTF-8 in names becomes U+FFFD instead of throwing.
  const std::string data_text =
      EscapeForScript(data.dump(-1, ' ', true, json::error_handler_t::replace));

  std::string html;
  html.reserve(data_text.size() + report_assets::ThreeJs().size() + 65536);
  html += "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n";
  html += "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n";
  html += "<title>" + EscapeHtml(options.title) + "</title>\n<style>\n";
  html += report_assets::ReportCss();
  // Installed before any other script so errors in three.js are recorded too;
  // the markers let a headless browser test tell success from failure.
  html +=
      "</style>\n<script>\n"
      "window.__reportErrors = [];\n"
      "window.__reportRecord = function (kind, message) {\n"
      "  window.__reportErrors.push(kind + ': ' + message);\n"
      "  document.documentElement.setAttribute('data-report-errors',"
      " window.__reportErrors.join(' | '));\n"
      "};\n"
      "window.addEventListener('error', function (e) {"
      " window.__reportRecord('error', e.message || String(e)); });\n"
      "window.addEventListener('unhandledrejection', function (e) {"
      " window.__reportRecord('unhandled rejection', String(e.reason)); });\n"
      "(function () {\n"
      "  var error = console.error, warn = console.warn;\n"
      "  console.error = function () { window.__reportRecord('console.error',"
      " Array.prototype.join.call(arguments, ' ')); error.apply(console, arguments); };\n"
      "  console.warn = function () { window.__reportRecord('console.warn',"
      " Array.prototype.join.call(arguments, ' ')); warn.apply(console, arguments); };\n"
      "})();\n</script>\n";
  html += "<script id=\"report-data\" type=\"application/json\">";
  html += data_text;
  html += "</script>\n";
  html += "<!-- three.js " DENSESFM_THREE_VERSION
          " (MIT License, Copyright 2010-2023 Three.js Authors) -->\n";
  html += "<script>\n";
  html += report_assets::ThreeJs();
  html += "\n</script>\n</head>\n<body>\n<script>\n";
  html += report_assets::ReportJs();
  html += "\n</script>\n</body>\n</html>\n";
  return html;
}

void WriteReport(const std::filesystem::path& summary_json, const Reconstruction& model,
                 const std::filesystem::path& html_out, const ReportOptions& options) {
  WriteFileAtomically(html_out, RenderReportHtml(summary_json, model, options));
}

void WriteReport(const std::filesystem::path& summary_json, const Reconstruction& model,
                 const std::filesystem::path& html_out) {
  WriteReport(summary_json, model, html_out, ReportOptions());
}

}  // namespace densesfm
