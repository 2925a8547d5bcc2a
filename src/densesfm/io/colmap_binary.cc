// COLMAP 3.8 binary model files (little-endian, the layout of COLMAP's
// Read/Write*Binary). Values are memcpy'd, so a read/write cycle is bit-exact.

#include <string>

#include "densesfm/io/binary_stream.h"
#include "densesfm/io/colmap_model.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

using io_detail::BinaryReader;
using io_detail::BinaryWriter;

// Smallest possible record sizes, used to reject impossible counts early.
constexpr size_t kMinCameraBytes = 4 + 4 + 8 + 8;
constexpr size_t kMinImageBytes = 4 + 7 * 8 + 4 + 1 + 8;
constexpr size_t kPoint2DBytes = 8 + 8 + 8;
constexpr size_t kMinPoint3DBytes = 8 + 3 * 8 + 3 + 8 + 8;
constexpr size_t kTrackElementBytes = 4 + 4;

void ReadCameras(const std::filesystem::path& path, Reconstruction* rec) {
  BinaryReader in(io_detail::ReadBinaryFile(path), path);
  const uint64_t count = in.ReadCount(kMinCameraBytes, "number of cameras");
  for (uint64_t i = 0; i < count; ++i) {
    Camera camera;
    camera.camera_id = in.Read<uint32_t>("camera_id");
    const int32_t model_id = in.Read<int32_t>("model_id");
    if (!IsSupportedCameraModel(model_id)) {
      ThrowError("{}: camera {} has unknown camera model id {}", path.string(), camera.camera_id,
                 model_id);
    }
    if (camera.camera_id == kInvalidCameraId) {
      ThrowError("{}: camera record {} has the reserved invalid id {}", path.string(), i,
                 camera.camera_id);
    }
    if (rec->Cameras().contains(camera.camera_id)) {
      ThrowError("{}: camera {} appears twice", path.string(), camera.camera_id);
    }
    camera.model_id = static_cast<CameraModelId>(model_id);
    camera.width = in.Read<uint64_t>("width");
    camera.height = in.Read<uint64_t>("height");
    const int num_params = CameraModelNumParams(camera.model_id);
    in.Require(static_cast<size_t>(num_params) * 8, "camera params");
    camera.params.resize(static_cast<size_t>(num_params));
    for (double& param : camera.params) param = in.Read<double>("camera params");
    rec->AddCamera(std::move(camera));
  }
  in.ExpectEnd();
}

void ReadImages(const std::filesystem::path& path, Reconstruction* rec) {
  BinaryReader in(io_detail::ReadBinaryFile(path), path);
  const uint64_t count = in.ReadCount(kMinImageBytes, "number of images");
  for (uint64_t i = 0; i < count; ++i) {
    Image image;
    image.image_id = in.Read<uint32_t>("image_id");
    if (image.image_id == kInvalidImageId) {
      ThrowError("{}: image record {} has the reserved invalid id {}", path.string(), i,
                 image.image_id);
    }
    if (rec->Images().contains(image.image_id)) {
      ThrowError("{}: image {} appears twice", path.string(), image.image_id);
    }
    const double qw = in.Read<double>("qw");
    const double qx = in.Read<double>("qx");
    const double qy = in.Read<double>("qy");
    const double qz = in.Read<double>("qz");
    // Not normalised: the binary round trip must be bit-exact.
    image.cam_from_world.rotation = Eigen::Quaterniond(qw, qx, qy, qz);
    for (int k = 0; k < 3; ++k) image.cam_from_world.translation[k] = in.Read<double>("t");
    image.camera_id = in.Read<uint32_t>("camera_id");
    image.name = in.ReadCString("image name");
    const uint64_t num_points2D = in.ReadCount(kPoint2DBytes, "number of points2D");
    image.points2D.resize(num_points2D);
    for (Point2D& point : image.points2D) {
      point.xy.x() = in.Read<double>("point2D x");
      point.xy.y() = in.Read<double>("point2D y");
      point.point3D_id = in.Read<uint64_t>("point3D_id");
    }
    rec->AddImage(std::move(image));
  }
  in.ExpectEnd();
}

void ReadPoints3D(const std::filesystem::path& path, Reconstruction* rec) {
  BinaryReader in(io_detail::ReadBinaryFile(path), path);
  const uint64_t count = in.ReadCount(kMinPoint3DBytes, "number of points3D");
  for (uint64_t i = 0; i < count; ++i) {
    const auto id = in.Read<uint64_t>("point3D_id");
    if (id == kInvalidPoint3DId) {
      ThrowError("{}: point record {} has the reserved invalid id", path.string(), i);
    }
    if (rec->Points3D().contains(id)) {
      ThrowError("{}: point {} appears twice", path.string(), id);
    }
    Point3D point;
    for (int k = 0; k < 3; ++k) point.xyz[k] = in.Read<double>("point xyz");
    for (int k = 0; k < 3; ++k) point.color[k] = in.Read<uint8_t>("point color");
    point.error = in.Read<double>("point error");
    const uint64_t track_length = in.ReadCount(kTrackElementBytes, "track length");
    point.track.resize(track_length);
    for (TrackElement& el : point.track) {
      el.image_id = in.Read<uint32_t>("track image_id");
      el.point2D_idx = in.Read<uint32_t>("track point2D_idx");
    }
    rec->InsertPoint3DUnlinked(id, std::move(point));
  }
  in.ExpectEnd();
}

std::string SerializeCameras(const Reconstruction& rec, const std::filesystem::path& path) {
  BinaryWriter out;
  out.Write<uint64_t>(rec.Cameras().size());
  for (const camera_t id : rec.Cameras().InsertionOrder()) {
    const Camera& camera = rec.Cameras().at(id);
    if (!camera.VerifyParams()) {
      ThrowError("{}: camera {} ({}) has {} parameters or non-finite values, expected {}",
                 path.string(), id, camera.ModelName(), camera.params.size(),
                 CameraModelNumParams(camera.model_id));
    }
    out.Write<uint32_t>(camera.camera_id);
    out.Write<int32_t>(static_cast<int32_t>(camera.model_id));
    out.Write<uint64_t>(camera.width);
    out.Write<uint64_t>(camera.height);
    for (const double param : camera.params) out.Write<double>(param);
  }
  return std::move(out.buffer());
}

std::string SerializeImages(const Reconstruction& rec, const std::filesystem::path& path) {
  BinaryWriter out;
  out.Write<uint64_t>(rec.Images().size());
  for (const image_t id : rec.Images().InsertionOrder()) {
    const Image& image = rec.Images().at(id);
    if (image.name.find('\0') != std::string::npos) {
      ThrowError("{}: image {} has a NUL byte in its name", path.string(), id);
    }
    const Eigen::Quaterniond& q = image.cam_from_world.rotation;
    out.Write<uint32_t>(image.image_id);
    out.Write<double>(q.w());
    out.Write<double>(q.x());
    out.Write<double>(q.y());
    out.Write<double>(q.z());
    for (int k = 0; k < 3; ++k) out.Write<double>(image.cam_from_world.translation[k]);
    out.Write<uint32_t>(image.camera_id);
    out.WriteCString(image.name);
    out.Write<uint64_t>(image.points2D.size());
    for (const Point2D& point : image.points2D) {
      out.Write<double>(point.xy.x());
      out.Write<double>(point.xy.y());
      out.Write<uint64_t>(point.point3D_id);
    }
  }
  return std::move(out.buffer());
}

std::string SerializePoints3D(const Reconstruction& rec) {
  BinaryWriter out;
  out.Write<uint64_t>(rec.Points3D().size());
  for (const point3D_t id : rec.Points3D().InsertionOrder()) {
    const Point3D& point = rec.Points3D().at(id);
    out.Write<uint64_t>(id);
    for (int k = 0; k < 3; ++k) out.Write<double>(point.xyz[k]);
    for (int k = 0; k < 3; ++k) out.Write<uint8_t>(point.color[k]);
    out.Write<double>(point.error);
    out.Write<uint64_t>(point.track.size());
    for (const TrackElement& el : point.track) {
      out.Write<uint32_t>(el.image_id);
      out.Write<uint32_t>(el.point2D_idx);
    }
  }
  return std::move(out.buffer());
}

}  // namespace

Reconstruction ReadColmapModelBinary(const std::filesystem::path& dir) {
  Reconstruction rec;
  ReadCameras(dir / "cameras.bin", &rec);
  ReadImages(dir / "images.bin", &rec);
  ReadPoints3D(dir / "points3D.bin", &rec);
  rec.Validate(dir.string());
  return rec;
}

void WriteColmapModelBinary(const Reconstruction& reconstruction,
                            const std::filesystem::path& dir) {
  // Serialise everything first so a bad model throws before any file changes.
  const std::string cameras = SerializeCameras(reconstruction, dir / "cameras.bin");
  const std::string images = SerializeImages(reconstruction, dir / "images.bin");
  const std::string points = SerializePoints3D(reconstruction);
  CreateDirectories(dir);
  WriteFileAtomically(dir / "cameras.bin", cameras);
  WriteFileAtomically(dir / "images.bin", images);
  WriteFileAtomically(dir / "points3D.bin", points);
}

}  // namespace densesfm
