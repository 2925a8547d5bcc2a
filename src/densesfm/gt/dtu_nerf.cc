// The two formats of neural-rendering data sets: IDR/NeuS cameras.npz (DTU,
// BlendedMVS) and NeRF transforms_*.json (Blender synthetic, instant-ngp).

#include <cmath>
#include <map>

#include <nlohmann/json.hpp>

#include "densesfm/gt/gt_import.h"
#include "densesfm/gt/gt_internal.h"
#include "densesfm/gt/image_size.h"
#include "densesfm/gt/npz.h"
#include "densesfm/gt/projection.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/string_util.h"

namespace densesfm {

using namespace gt_internal;

namespace {

// A 4x4 (or 3x4) array as its top 3x4 block; `source` names it in errors.
Eigen::Matrix4d ToMatrix4(const NpyArray& array, const std::string& source) {
  if (array.shape.size() != 2 || (array.shape[0] != 3 && array.shape[0] != 4) ||
      array.shape[1] != 4) {
    ThrowError("{}: expected a 4x4 matrix", source);
  }
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  for (size_t r = 0; r < array.shape[0]; ++r) {
    for (size_t c = 0; c < 4; ++c) m(r, c) = array.data[r * 4 + c];
  }
  if (!m.allFinite()) ThrowError("{}: non-finite values", source);
  return m;
}

// The image of each camera index that has one. In the IDR/NeuS layout an
// image's file number is its camera index (images/000003.png is world_mat_3),
// so a folder may hold any subset of the views. A folder whose names are not
// all camera numbers pairs its sorted images with the cameras in order, which
// needs one image per camera.
std::map<long long, std::filesystem::path> ImagesByCameraIndex(
    const std::vector<std::filesystem::path>& images,
    const std::map<long long, const NpyArray*>& world_mats, const std::filesystem::path& file,
    const std::filesystem::path& image_dir) {
  std::map<long long, std::filesystem::path> by_index;
  std::string unnumbered;  // The first image that names no camera.
  for (const std::filesystem::path& image : images) {
    const auto index = ParseInt(image.stem().string());
    if (!index || world_mats.count(*index) == 0 || by_index.count(*index) != 0) {
      unnumbered = image.filename().string();
      break;
    }
    by_index[*index] = image;
  }
  if (unnumbered.empty()) return by_index;
  if (images.size() != world_mats.size()) {
    ThrowError(
        "{}: {} cameras but {} images in {}, and image '{}' names no camera "
        "(image N.png, e.g. 000003.png, belongs to world_mat_N)",
        file.string(), world_mats.size(), images.size(), image_dir.string(), unnumbered);
  }
  by_index.clear();
  size_t k = 0;
  for (const auto& entry : world_mats) by_index[entry.first] = images[k++];
  return by_index;
}

}  // namespace

Reconstruction ImportDtu(const std::filesystem::path& input, const GtImportOptions& options) {
  std::error_code ec;
  std::filesystem::path file = input;
  std::filesystem::path dir = input.parent_path();
  if (std::filesystem::is_directory(input, ec)) {
    dir = input;
    file = input / "cameras.npz";
    if (!std::filesystem::is_regular_file(file, ec)) file = input / "cameras_sphere.npz";
    if (!std::filesystem::is_regular_file(file, ec)) {
      ThrowError("{}: no cameras.npz or cameras_sphere.npz found", input.string());
    }
  } else if (!std::filesystem::exists(input, ec)) {
    ThrowError("{}: no such file or directory", input.string());
  }
  const auto arrays = ReadNpz(file);
  // world_mat_<i>, sorted by the number i (not by string).
  std::map<long long, const NpyArray*> world_mats;
  for (const auto& [name, array] : arrays) {
    if (!StartsWith(name, "world_mat_") || StartsWith(name, "world_mat_inv_")) continue;
    const auto index = ParseInt(std::string_view(name).substr(10));
    if (!index || *index < 0) ThrowError("{}: unexpected array name '{}'", file.string(), name);
    world_mats[*index] = &array;
  }
  if (world_mats.empty()) ThrowError("{}: no world_mat_<i> arrays found", file.string());

  std::vector<std::filesystem::path> images;
  std::filesystem::path image_dir;
  for (const char* sub : {"image", "images", "rgb"}) {
    if (std::filesystem::is_directory(dir / sub, ec)) {
      image_dir = dir / sub;
      images = ListImageFiles(image_dir);
      if (!images.empty()) break;
    }
  }
  const std::map<long long, std::filesystem::path> image_of =
      ImagesByCameraIndex(images, world_mats, file, image_dir);

  std::vector<GtView> views;
  for (const auto& [index, world_array] : world_mats) {
    if (!images.empty() && image_of.count(index) == 0) continue;  // A view not in the folder.
    const std::string source = fmt::format("{}:world_mat_{}", file.string(), index);
    Eigen::Matrix4d P = ToMatrix4(*world_array, source);
    const auto scale_it = arrays.find(fmt::format("scale_mat_{}", index));
    if (options.dtu_use_scale_mat && scale_it != arrays.end()) {
      P = P * ToMatrix4(scale_it->second, fmt::format("{}:scale_mat_{}", file.string(), index));
    }
    GtView view;
    DecomposeProjectionMatrix(P.topRows<3>(), source, &view.K, &view.cam_from_world);
    view.K = CheckCalibration(view.K, source);
    std::optional<std::filesystem::path> image;
    if (!images.empty()) {
      image = image_of.at(index);
      view.name = image->filename().string();
    } else {
      view.name = fmt::format("{:06d}.png", index);
    }
    const ImageSize size = ResolveImageSize(image, options, source);
    view.width = size.width;
    view.height = size.height;
    views.push_back(std::move(view));
  }
  return BuildGtReconstruction(views, options, file.string());
}

namespace {

std::optional<double> OptionalNumber(const nlohmann::json& frame, const nlohmann::json& top,
                                     const char* key, const std::string& source) {
  for (const nlohmann::json* object : {&frame, &top}) {
    if (object->is_object() && object->contains(key)) {
      const nlohmann::json& value = (*object)[key];
      if (!value.is_number()) ThrowError("{}: '{}' is not a number", source, key);
      const double number = value.get<double>();
      if (!std::isfinite(number)) ThrowError("{}: '{}' is not finite", source, key);
      return number;
    }
  }
  return std::nullopt;
}

void AppendNerfViews(const std::filesystem::path& file, const GtImportOptions& options,
                     std::vector<GtView>* views) {
  const std::string path = file.string();
  nlohmann::json root;
  try {
    root = nlohmann::json::parse(ReadFileToString(file));
  } catch (const nlohmann::json::exception& e) {  // parse_error, out_of_range (overflow)
    ThrowError("{}: invalid JSON: {}", path, e.what());
  }
  if (!root.is_object() || !root.contains("frames") || !root["frames"].is_array()) {
    ThrowError("{}: no 'frames' array", path);
  }
  const std::filesystem::path base = file.parent_path();
  size_t frame_index = 0;
  for (const nlohmann::json& frame : root["frames"]) {
    const std::string source = fmt::format("{}: frame {}", path, frame_index++);
    if (!frame.is_object() || !frame.contains("file_path") || !frame["file_path"].is_string()) {
      ThrowError("{}: missing 'file_path'", source);
    }
    std::string name = frame["file_path"].get<std::string>();
    while (StartsWith(name, "./")) name = name.substr(2);
    // Blender synthetic scenes omit the extension ("./train/r_0").
    std::error_code ec;
    if (!IsImageFileName(name)) {
      for (const char* ext : {".png", ".jpg", ".jpeg", ".PNG", ".JPG"}) {
        if (std::filesystem::is_regular_file(base / (name + ext), ec)) {
          name += ext;
          break;
        }
      }
    }
    const std::filesystem::path image = base / name;

    std::optional<double> w = OptionalNumber(frame, root, "w", source);
    std::optional<double> h = OptionalNumber(frame, root, "h", source);
    ImageSize size;
    if (w && h) {
      size = ImageSizeFromNumbers(*w, *h, source);
    } else {
      size = ResolveImageSize(image, options, source);
    }
    const double width = static_cast<double>(size.width);
    const double height = static_cast<double>(size.height);
    std::optional<double> fx = OptionalNumber(frame, root, "fl_x", source);
    std::optional<double> fy = OptionalNumber(frame, root, "fl_y", source);
    if (!fx) {
      const auto angle_x = OptionalNumber(frame, root, "camera_angle_x", source);
      if (!angle_x) ThrowError("{}: neither 'fl_x' nor 'camera_angle_x' given", source);
      if (!(*angle_x > 0.0 && *angle_x < M_PI)) {
        ThrowError("{}: camera_angle_x {} out of (0, pi)", source, *angle_x);
      }
      fx = 0.5 * width / std::tan(0.5 * *angle_x);
    }
    if (!fy) {
      const auto angle_y = OptionalNumber(frame, root, "camera_angle_y", source);
      fy = angle_y ? 0.5 * height / std::tan(0.5 * *angle_y) : *fx;
    }
    // The image centre in COLMAP's convention is (w/2, h/2).
    const double cx = OptionalNumber(frame, root, "cx", source).value_or(0.5 * width);
    const double cy = OptionalNumber(frame, root, "cy", source).value_or(0.5 * height);

    if (!frame.contains("transform_matrix") || !frame["transform_matrix"].is_array()) {
      ThrowError("{}: missing 'transform_matrix'", source);
    }
    const nlohmann::json& rows = frame["transform_matrix"];
    if (rows.size() != 4 && rows.size() != 3) {
      ThrowError("{}: 'transform_matrix' must be 4x4", source);
    }
    Eigen::Matrix4d world_from_cam_gl = Eigen::Matrix4d::Identity();
    for (size_t r = 0; r < rows.size(); ++r) {
      if (!rows[r].is_array() || rows[r].size() != 4) {
        ThrowError("{}: 'transform_matrix' must be 4x4", source);
      }
      for (size_t c = 0; c < 4; ++c) {
        if (!rows[r][c].is_number()) ThrowError("{}: 'transform_matrix' has a non-number", source);
        world_from_cam_gl(r, c) = rows[r][c].get<double>();
      }
    }
    if (!world_from_cam_gl.allFinite()) ThrowError("{}: non-finite transform_matrix", source);
    // OpenGL camera axes (x right, y up, z back) -> OpenCV (x right, y down,
    // z forward): flip the y and z columns. Stored matrices are float32, so
    // snap to the nearest rotation.
    Eigen::Matrix3d R_wc = world_from_cam_gl.topLeftCorner<3, 3>();
    R_wc.col(1) *= -1.0;
    R_wc.col(2) *= -1.0;
    R_wc = NearestRotation(R_wc, 1e-3, source);

    GtView view;
    view.name = name;
    view.K << *fx, 0.0, cx, 0.0, *fy, cy, 0.0, 0.0, 1.0;
    view.K = CheckCalibration(view.K, source);
    view.width = size.width;
    view.height = size.height;
    view.cam_from_world = CamFromWorldFromCenter(R_wc, world_from_cam_gl.topRightCorner<3, 1>());
    views->push_back(std::move(view));
  }
}

}  // namespace

Reconstruction ImportNerf(const std::filesystem::path& input, const GtImportOptions& options) {
  std::error_code ec;
  std::vector<std::filesystem::path> files;
  if (std::filesystem::is_directory(input, ec)) {
    if (std::filesystem::is_regular_file(input / "transforms.json", ec)) {
      files.push_back(input / "transforms.json");
    } else {
      for (const char* split : {"train", "val", "test"}) {
        const auto file = input / fmt::format("transforms_{}.json", split);
        if (std::filesystem::is_regular_file(file, ec)) files.push_back(file);
      }
    }
    if (files.empty()) {
      ThrowError("{}: no transforms.json or transforms_{{train,val,test}}.json found",
                 input.string());
    }
  } else if (std::filesystem::exists(input, ec)) {
    files.push_back(input);
  } else {
    ThrowError("{}: no such file or directory", input.string());
  }
  std::vector<GtView> views;
  for (const auto& file : files) AppendNerfViews(file, options, &views);
  return BuildGtReconstruction(views, options, input.string());
}

}  // namespace densesfm
