#pragma once
// Ground-truth importers: turn the camera files of benchmark data sets into a
// Reconstruction with PINHOLE cameras and cam_from_world poses (no points).
// Image names match the image files, so the result can be compared directly
// with a reconstruction of the same images.

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/reconstruction.h"

namespace densesfm {

enum class GtFormat { kStrecha, kMiddlebury, kProjMatrix, kDtu, kNerf };

// "strecha", "middlebury", "projmatrix", "dtu", "nerf"; throws Error otherwise.
GtFormat GtFormatFromName(std::string_view name);
std::string GtFormatName(GtFormat format);

struct GtImportOptions {
  // DTU/IDR: P = world_mat * scale_mat (the normalised frame used by IDR and
  // NeuS). False keeps the original metric frame of world_mat.
  bool dtu_use_scale_mat = true;
  // All images share one camera when every intrinsic differs from the mean by
  // at most this many pixels (decomposed projection matrices differ in the
  // last digits even when the camera is the same). 0 = only exact equality.
  double camera_share_tolerance_px = 1e-3;
  // Image size used when neither the GT file nor an image file gives it
  // (0 = unknown, which is then an error).
  uint64_t image_width = 0;
  uint64_t image_height = 0;

  void Check() const;
};

// One view before cameras are merged: K's skew is dropped (PINHOLE).
struct GtView {
  std::string name;
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  uint64_t width = 0;
  uint64_t height = 0;
  Rigid3d cam_from_world;
};

// Image ids 1..N in the given order; one camera, or one per view (see
// GtImportOptions::camera_share_tolerance_px). Throws on duplicate names.
Reconstruction BuildGtReconstruction(const std::vector<GtView>& views,
                                     const GtImportOptions& options, const std::string& source);

// Each importer takes the data set folder (or, where noted, the GT file).
// strecha: DIR/gt_dense_cameras/*.camera, or DIR/*.camera.
Reconstruction ImportStrecha(const std::filesystem::path& input, const GtImportOptions& options);
// middlebury: DIR/*_par.txt (or the file); image sizes from the image files.
Reconstruction ImportMiddlebury(const std::filesystem::path& input, const GtImportOptions& options);
// projmatrix: DIR/cameras/*.projmatrix (or DIR/*.projmatrix), images with the
// same stem in DIR/images/ (or beside the camera files).
Reconstruction ImportProjMatrix(const std::filesystem::path& input, const GtImportOptions& options);
// dtu: DIR/cameras.npz or DIR/cameras_sphere.npz (or the file), images in
// DIR/image/ (sorted, i-th file = camera i) or named 000000.png... by index.
Reconstruction ImportDtu(const std::filesystem::path& input, const GtImportOptions& options);
// nerf: a transforms_*.json file, or DIR/transforms.json, or all of
// DIR/transforms_{train,val,test}.json that exist.
Reconstruction ImportNerf(const std::filesystem::path& input, const GtImportOptions& options);

Reconstruction ImportGroundTruth(GtFormat format, const std::filesystem::path& input,
                                 const GtImportOptions& options);

}  // namespace densesfm
