#include "densesfm/gt/gt_import.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include <spdlog/spdlog.h>

#include "densesfm/gt/gt_internal.h"
#include "densesfm/gt/image_size.h"
#include "densesfm/gt/projection.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/string_util.h"

namespace densesfm {

namespace gt_internal {

std::vector<NumberedLine> ReadDataLines(const std::filesystem::path& path) {
  std::istringstream stream(ReadFileToString(path));
  std::vector<NumberedLine> lines;
  std::string text;
  int number = 0;
  while (std::getline(stream, text)) {
    ++number;
    const std::string_view trimmed = Trim(text);
    if (trimmed.empty() || trimmed.front() == '#') continue;
    lines.push_back({number, SplitWhitespace(trimmed)});
  }
  return lines;
}

std::vector<double> ParseNumbers(const std::filesystem::path& path, const NumberedLine& line,
                                 size_t first, size_t count) {
  if (line.tokens.size() != first + count) {
    ThrowError("{}:{}: expected {} values, found {}", path.string(), line.number, first + count,
               line.tokens.size());
  }
  std::vector<double> values;
  values.reserve(count);
  for (size_t i = first; i < first + count; ++i) {
    const auto value = ParseDouble(line.tokens[i]);
    if (!value) {
      ThrowError("{}:{}: '{}' is not a finite number", path.string(), line.number, line.tokens[i]);
    }
    values.push_back(*value);
  }
  return values;
}

void RequireDirectory(const std::filesystem::path& dir) {
  std::error_code ec;
  if (!std::filesystem::exists(dir, ec)) ThrowError("{}: no such file or directory", dir.string());
  if (!std::filesystem::is_directory(dir, ec)) ThrowError("{}: not a directory", dir.string());
}

std::vector<std::filesystem::path> ListFiles(const std::filesystem::path& dir,
                                             const std::string& suffix) {
  std::vector<std::filesystem::path> files;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    if (entry.is_regular_file() && EndsWith(entry.path().filename().string(), suffix)) {
      files.push_back(entry.path());
    }
  }
  if (ec) ThrowError("{}: cannot list directory: {}", dir.string(), ec.message());
  std::sort(files.begin(), files.end(),
            [](const auto& a, const auto& b) { return a.filename() < b.filename(); });
  return files;
}

std::vector<std::filesystem::path> ListImageFiles(const std::filesystem::path& dir) {
  std::vector<std::filesystem::path> images;
  for (const auto& file : ListFiles(dir, "")) {
    if (IsImageFileName(file)) images.push_back(file);
  }
  return images;
}

ImageSize ResolveImageSize(const std::optional<std::filesystem::path>& image_path,
                           const GtImportOptions& options, const std::string& source) {
  std::error_code ec;
  if (image_path && std::filesystem::is_regular_file(*image_path, ec)) {
    return ReadImageSize(*image_path);
  }
  if (options.image_width > 0 && options.image_height > 0) {
    return {options.image_width, options.image_height};
  }
  ThrowError("{}: image size unknown (image file {} not found; pass an image size)", source,
             image_path ? "'" + image_path->string() + "'" : std::string("name"));
}

ImageSize ImageSizeFromNumbers(double width, double height, const std::string& where) {
  auto valid = [](double side) {
    return side >= 1.0 && side <= kMaxImageSide && side == std::floor(side);
  };
  if (!valid(width) || !valid(height)) {
    ThrowError("{}: invalid image size {}x{} (whole numbers from 1 to {} expected)", where, width,
               height, kMaxImageSide);
  }
  return {static_cast<uint64_t>(width), static_cast<uint64_t>(height)};
}

Eigen::Matrix3d CheckCalibration(const Eigen::Matrix3d& K_in, const std::string& source) {
  if (!K_in.allFinite() || K_in(2, 2) == 0.0) ThrowError("{}: invalid calibration matrix", source);
  const Eigen::Matrix3d K = K_in / K_in(2, 2);
  if (std::abs(K(1, 0)) > 1e-9 * std::abs(K(1, 1)) || std::abs(K(2, 0)) > 1e-9 ||
      std::abs(K(2, 1)) > 1e-9) {
    ThrowError("{}: calibration matrix is not upper triangular", source);
  }
  if (!(K(0, 0) > 0.0) || !(K(1, 1) > 0.0)) {
    ThrowError("{}: focal lengths must be positive (fx={}, fy={})", source, K(0, 0), K(1, 1));
  }
  if (std::abs(K(0, 1)) > 1e-4 * K(0, 0)) {
    spdlog::warn("{}: skew {} dropped (PINHOLE has none)", source, K(0, 1));
  }
  return K;
}

Rigid3d CamFromWorldFromCenter(const Eigen::Matrix3d& world_from_cam_rotation,
                               const Eigen::Vector3d& center) {
  const Eigen::Matrix3d R = world_from_cam_rotation.transpose();
  Eigen::Quaterniond q(R);
  q.normalize();
  return Rigid3d(q, -R * center);
}

}  // namespace gt_internal

using namespace gt_internal;

GtFormat GtFormatFromName(std::string_view name) {
  const std::string lower = ToLower(name);
  if (lower == "strecha") return GtFormat::kStrecha;
  if (lower == "middlebury") return GtFormat::kMiddlebury;
  if (lower == "projmatrix") return GtFormat::kProjMatrix;
  if (lower == "dtu") return GtFormat::kDtu;
  if (lower == "nerf") return GtFormat::kNerf;
  ThrowError("unknown ground-truth format '{}' (strecha, middlebury, projmatrix, dtu, nerf)", name);
}

std::string GtFormatName(GtFormat format) {
  switch (format) {
    case GtFormat::kStrecha: return "strecha";
    case GtFormat::kMiddlebury: return "middlebury";
    case GtFormat::kProjMatrix: return "projmatrix";
    case GtFormat::kDtu: return "dtu";
    case GtFormat::kNerf: return "nerf";
  }
  return "unknown";
}

void GtImportOptions::Check() const {
  DENSESFM_CHECK_OPTION("gt", camera_share_tolerance_px >= 0.0);
  DENSESFM_CHECK_OPTION("gt", (image_width == 0) == (image_height == 0));
}

Reconstruction BuildGtReconstruction(const std::vector<GtView>& views,
                                     const GtImportOptions& options, const std::string& source) {
  options.Check();
  if (views.empty()) ThrowError("{}: no cameras found", source);
  std::set<std::string> names;
  for (const GtView& view : views) {
    if (!names.insert(view.name).second) {
      ThrowError("{}: image name '{}' appears twice", source, view.name);
    }
  }
  auto params_of = [](const GtView& v) {
    return std::vector<double>{v.K(0, 0), v.K(1, 1), v.K(0, 2), v.K(1, 2)};
  };
  // Share one camera when the intrinsics agree within the tolerance; the mean
  // is exact for identical values only if we avoid summing them, so identical
  // views keep the first view's parameters bit for bit.
  bool share = true;
  bool identical = true;
  std::vector<double> mean(4, 0.0);
  for (const GtView& view : views) {
    const auto params = params_of(view);
    for (int i = 0; i < 4; ++i) mean[i] += params[i] / static_cast<double>(views.size());
    if (view.width != views[0].width || view.height != views[0].height) share = false;
    if (params != params_of(views[0])) identical = false;
  }
  for (const GtView& view : views) {
    const auto params = params_of(view);
    for (int i = 0; i < 4; ++i) {
      if (std::abs(params[i] - mean[i]) > options.camera_share_tolerance_px) share = false;
    }
  }
  share = share && (identical || options.camera_share_tolerance_px > 0.0);

  Reconstruction reconstruction;
  image_t image_id = 1;
  for (const GtView& view : views) {
    const camera_t camera_id = share ? 1 : image_id;
    if (!share || image_id == 1) {
      Camera camera;
      camera.camera_id = camera_id;
      camera.model_id = CameraModelId::kPinhole;
      camera.width = view.width;
      camera.height = view.height;
      camera.params = share && !identical ? mean : params_of(view);
      if (!camera.VerifyParams() || camera.width == 0 || camera.height == 0) {
        ThrowError("{}: invalid intrinsics for '{}'", source, view.name);
      }
      reconstruction.AddCamera(std::move(camera));
    }
    if (!view.cam_from_world.translation.allFinite() ||
        !view.cam_from_world.rotation.coeffs().allFinite()) {
      ThrowError("{}: non-finite pose for '{}'", source, view.name);
    }
    Image image;
    image.image_id = image_id;
    image.name = view.name;
    image.camera_id = camera_id;
    image.cam_from_world = view.cam_from_world;
    reconstruction.AddImage(std::move(image));
    ++image_id;
  }
  return reconstruction;
}

Reconstruction ImportStrecha(const std::filesystem::path& input, const GtImportOptions& options) {
  RequireDirectory(input);
  std::filesystem::path dir = input / "gt_dense_cameras";
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) dir = input;
  const auto files = ListFiles(dir, ".camera");
  if (files.empty()) ThrowError("{}: no *.camera files found", dir.string());
  std::vector<GtView> views;
  for (const auto& file : files) {
    const auto lines = ReadDataLines(file);
    if (lines.size() != 9) {
      ThrowError("{}: expected 9 lines (K, distortion, R, C, size), found {}", file.string(),
                 lines.size());
    }
    Eigen::Matrix3d K, R;
    for (int r = 0; r < 3; ++r) {
      const auto k_row = ParseNumbers(file, lines[r], 0, 3);
      const auto r_row = ParseNumbers(file, lines[4 + r], 0, 3);
      for (int c = 0; c < 3; ++c) {
        K(r, c) = k_row[c];
        R(r, c) = r_row[c];
      }
    }
    const auto distortion = ParseNumbers(file, lines[3], 0, 3);
    for (double k : distortion) {
      if (k != 0.0) {
        spdlog::warn("{}: non-zero distortion dropped (PINHOLE); images must be undistorted",
                     file.string());
        break;
      }
    }
    const auto c = ParseNumbers(file, lines[7], 0, 3);
    const auto size = ParseNumbers(file, lines[8], 0, 2);
    const ImageSize image_size = ImageSizeFromNumbers(
        size[0], size[1], fmt::format("{}:{}", file.string(), lines[8].number));
    // Orthonormal only to ~1e-6 in the files: snap to the nearest rotation.
    R = NearestRotation(R, 1e-3, file.string());
    GtView view;
    view.name = file.filename().string();
    view.name.resize(view.name.size() - std::string(".camera").size());
    view.K = CheckCalibration(K, file.string());
    view.width = image_size.width;
    view.height = image_size.height;
    view.cam_from_world = CamFromWorldFromCenter(R, Eigen::Vector3d(c[0], c[1], c[2]));
    views.push_back(std::move(view));
  }
  return BuildGtReconstruction(views, options, dir.string());
}

Reconstruction ImportMiddlebury(const std::filesystem::path& input,
                                const GtImportOptions& options) {
  std::error_code ec;
  std::filesystem::path file = input;
  if (std::filesystem::is_directory(input, ec)) {
    const auto files = ListFiles(input, "_par.txt");
    if (files.empty()) ThrowError("{}: no *_par.txt file found", input.string());
    if (files.size() > 1) {
      ThrowError("{}: several *_par.txt files; pass one of them as the input", input.string());
    }
    file = files[0];
  } else if (!std::filesystem::exists(input, ec)) {
    ThrowError("{}: no such file or directory", input.string());
  }
  const std::filesystem::path image_dir = file.parent_path();
  const auto lines = ReadDataLines(file);
  if (lines.empty()) ThrowError("{}: empty file", file.string());
  if (lines[0].tokens.size() != 1 || !ParseUnsigned(lines[0].tokens[0])) {
    ThrowError("{}:{}: expected the number of images", file.string(), lines[0].number);
  }
  const size_t num_images = *ParseUnsigned(lines[0].tokens[0]);
  if (lines.size() - 1 != num_images) {
    ThrowError("{}: declares {} images but has {} camera lines", file.string(), num_images,
               lines.size() - 1);
  }
  std::vector<GtView> views;
  for (size_t i = 1; i < lines.size(); ++i) {
    const NumberedLine& line = lines[i];
    if (line.tokens.empty()) continue;
    const auto v = ParseNumbers(file, line, 1, 21);
    const std::string where = fmt::format("{}:{}", file.string(), line.number);
    const Eigen::Matrix3d K = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(&v[0]);
    const Eigen::Matrix3d R = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(&v[9]);
    // Calibrated rotations are orthonormal only to ~1e-6; snap them so the
    // quaternion does not depend on how the non-rotation part is discarded.
    const Eigen::Matrix3d rotation = NearestRotation(R, 1e-3, where);
    GtView view;
    view.name = line.tokens[0];
    view.K = CheckCalibration(K, where);
    const ImageSize size = ResolveImageSize(image_dir / view.name, options, where);
    view.width = size.width;
    view.height = size.height;
    view.cam_from_world =
        Rigid3d(Eigen::Quaterniond(rotation), Eigen::Vector3d(v[18], v[19], v[20]));
    views.push_back(std::move(view));
  }
  return BuildGtReconstruction(views, options, file.string());
}

Reconstruction ImportProjMatrix(const std::filesystem::path& input,
                                const GtImportOptions& options) {
  RequireDirectory(input);
  std::error_code ec;
  std::filesystem::path camera_dir = input / "cameras";
  if (!std::filesystem::is_directory(camera_dir, ec)) camera_dir = input;
  const auto files = ListFiles(camera_dir, ".projmatrix");
  if (files.empty()) ThrowError("{}: no *.projmatrix files found", camera_dir.string());
  // Images carry the camera file's stem (cameras/001.projmatrix <-> images/001.png).
  std::vector<std::filesystem::path> images;
  for (const auto& dir : {input / "images", camera_dir.parent_path() / "images", camera_dir}) {
    if (std::filesystem::is_directory(dir, ec)) {
      images = ListImageFiles(dir);
      if (!images.empty()) break;
    }
  }
  std::vector<GtView> views;
  for (const auto& file : files) {
    const auto lines = ReadDataLines(file);
    if (lines.size() != 3) {
      ThrowError("{}: expected 3 rows of a 3x4 matrix, found {}", file.string(), lines.size());
    }
    Matrix3x4d P;
    for (int r = 0; r < 3; ++r) {
      const auto row = ParseNumbers(file, lines[r], 0, 4);
      for (int c = 0; c < 4; ++c) P(r, c) = row[c];
    }
    GtView view;
    DecomposeProjectionMatrix(P, file.string(), &view.K, &view.cam_from_world);
    view.K = CheckCalibration(view.K, file.string());
    const std::string stem = file.stem().string();
    std::optional<std::filesystem::path> image;
    for (const auto& candidate : images) {
      if (candidate.stem().string() == stem) {
        image = candidate;
        break;
      }
    }
    view.name = image ? image->filename().string() : stem + ".png";
    const ImageSize size = ResolveImageSize(image, options, file.string());
    view.width = size.width;
    view.height = size.height;
    views.push_back(std::move(view));
  }
  return BuildGtReconstruction(views, options, camera_dir.string());
}

Reconstruction ImportGroundTruth(GtFormat format, const std::filesystem::path& input,
                                 const GtImportOptions& options) {
  options.Check();
  switch (format) {
    case GtFormat::kStrecha: return ImportStrecha(input, options);
    case GtFormat::kMiddlebury: return ImportMiddlebury(input, options);
    case GtFormat::kProjMatrix: return ImportProjMatrix(input, options);
    case GtFormat::kDtu: return ImportDtu(input, options);
    case GtFormat::kNerf: return ImportNerf(input, options);
  }
  ThrowError("unknown ground-truth format");
}

}  // namespace densesfm
