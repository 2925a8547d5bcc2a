#pragma once
// Functions shared by the importer sources (not part of the public API).

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "densesfm/gt/gt_import.h"
#include "densesfm/gt/image_size.h"

namespace densesfm::gt_internal {

// A non-blank, non-comment line of a text file with its 1-based number.
struct NumberedLine {
  int number = 0;
  std::vector<std::string> tokens;
};
std::vector<NumberedLine> ReadDataLines(const std::filesystem::path& path);

// Tokens [first, first + count) as finite doubles; the line must have exactly
// first + count tokens. Errors read "file:line: ...".
std::vector<double> ParseNumbers(const std::filesystem::path& path, const NumberedLine& line,
                                 size_t first, size_t count);

// Regular files in dir whose name ends with suffix, sorted by name.
std::vector<std::filesystem::path> ListFiles(const std::filesystem::path& dir,
                                             const std::string& suffix);
std::vector<std::filesystem::path> ListImageFiles(const std::filesystem::path& dir);

void RequireDirectory(const std::filesystem::path& dir);

// Size of an existing image file, else the options' size, else an Error.
ImageSize ResolveImageSize(const std::optional<std::filesystem::path>& image_path,
                           const GtImportOptions& options, const std::string& source);

// An image size given as numbers in a ground-truth file: whole, at least 1 and at
// most kMaxImageSide (so the conversion to integers is defined). Errors name `where`.
inline constexpr double kMaxImageSide = 1e6;
ImageSize ImageSizeFromNumbers(double width, double height, const std::string& where);

// Normalises K by K(2,2), checks it is finite with positive focal lengths.
Eigen::Matrix3d CheckCalibration(const Eigen::Matrix3d& K, const std::string& source);

// cam_from_world from a camera-to-world rotation (columns = camera axes in
// world) and the camera centre.
Rigid3d CamFromWorldFromCenter(const Eigen::Matrix3d& world_from_cam_rotation,
                               const Eigen::Vector3d& center);

}  // namespace densesfm::gt_internal
