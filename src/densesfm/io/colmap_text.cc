// COLMAP 3.8 text model files. Parsing is strict (exact token counts, whole
// tokens must be numbers) so that malformed files fail with file:line instead
// of being half-read the way stream extraction would.

#include <limits>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "densesfm/io/binary_stream.h"
#include "densesfm/io/colmap_model.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/string_util.h"

namespace densesfm {
namespace {

// Walks a text file line by line, remembering the line number for messages.
class LineReader {
 public:
  explicit LineReader(const std::filesystem::path& path)
      : path_(path), text_(io_detail::ReadBinaryFile(path)) {}

  // Next line that is neither blank nor a '#' comment, trimmed.
  bool NextDataLine(std::string_view* line) {
    while (NextRawLine(line)) {
      if (!line->empty() && line->front() != '#') return true;
    }
    return false;
  }

  // Next line as is (trimmed), even when blank: images.txt's POINTS2D line.
  bool NextRawLine(std::string_view* line) {
    if (pos_ >= text_.size()) return false;
    size_t end = text_.find('\n', pos_);
    if (end == std::string::npos) end = text_.size();
    *line = Trim(std::string_view(text_).substr(pos_, end - pos_));
    pos_ = end + 1;
    ++line_number_;
    return true;
  }

  template <typename... Args>
  [[noreturn]] void Fail(fmt::format_string<Args...> format, Args&&... args) const {
    ThrowError("{}:{}: {}", path_.string(), line_number_,
               fmt::format(format, std::forward<Args>(args)...));
  }

  template <typename T>
  T ParseUnsignedAs(const std::string& token, const char* what) const {
    const auto value = ParseUnsigned(token);
    if (!value || *value > std::numeric_limits<T>::max()) {
      Fail("{} '{}' is not an integer in [0, {}]", what, token, std::numeric_limits<T>::max());
    }
    return static_cast<T>(*value);
  }

  double ParseFinite(const std::string& token, const char* what) const {
    const auto value = ParseDouble(token);
    if (!value) Fail("{} '{}' is not a finite number", what, token);
    return *value;
  }

 private:
  std::filesystem::path path_;
  std::string text_;
  size_t pos_ = 0;
  size_t line_number_ = 0;
};

void ReadCamerasText(const std::filesystem::path& path, Reconstruction* rec) {
  LineReader in(path);
  std::string_view line;
  while (in.NextDataLine(&line)) {
    const std::vector<std::string> tokens = SplitWhitespace(line);
    if (tokens.size() < 4) {
      in.Fail("expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[], got {} tokens", tokens.size());
    }
    Camera camera;
    camera.camera_id = in.ParseUnsignedAs<camera_t>(tokens[0], "camera id");
    if (camera.camera_id == kInvalidCameraId) in.Fail("camera id {} is reserved", tokens[0]);
    if (rec->Cameras().contains(camera.camera_id)) {
      in.Fail("camera {} appears twice", camera.camera_id);
    }
    camera.model_id = CameraModelNameToId(tokens[1]);
    if (camera.model_id == CameraModelId::kInvalid) {
      in.Fail("unknown camera model '{}'", tokens[1]);
    }
    camera.width = in.ParseUnsignedAs<uint64_t>(tokens[2], "width");
    camera.height = in.ParseUnsignedAs<uint64_t>(tokens[3], "height");
    const size_t num_params = static_cast<size_t>(CameraModelNumParams(camera.model_id));
    if (tokens.size() - 4 != num_params) {
      in.Fail("camera model {} takes {} parameters ({}), got {}", tokens[1], num_params,
              camera.ParamsInfo(), tokens.size() - 4);
    }
    for (size_t k = 0; k < num_params; ++k) {
      camera.params.push_back(in.ParseFinite(tokens[4 + k], "camera parameter"));
    }
    rec->AddCamera(std::move(camera));
  }
}

void ReadImagesText(const std::filesystem::path& path, Reconstruction* rec) {
  LineReader in(path);
  std::string_view line;
  while (in.NextDataLine(&line)) {
    const std::vector<std::string> tokens = SplitWhitespace(line);
    if (tokens.size() != 10) {
      in.Fail("expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, got {} tokens",
              tokens.size());
    }
    Image image;
    image.image_id = in.ParseUnsignedAs<image_t>(tokens[0], "image id");
    if (image.image_id == kInvalidImageId) in.Fail("image id {} is reserved", tokens[0]);
    if (rec->Images().contains(image.image_id)) in.Fail("image {} appears twice", image.image_id);
    double v[7];
    for (int k = 0; k < 7; ++k) v[k] = in.ParseFinite(tokens[1 + k], "pose value");
    image.cam_from_world.rotation = Eigen::Quaterniond(v[0], v[1], v[2], v[3]);
    image.cam_from_world.translation = Eigen::Vector3d(v[4], v[5], v[6]);
    image.camera_id = in.ParseUnsignedAs<camera_t>(tokens[8], "camera id");
    image.name = tokens[9];
    if (!in.NextRawLine(&line)) in.Fail("image {} has no POINTS2D line", image.image_id);
    const std::vector<std::string> points = SplitWhitespace(line);
    if (points.size() % 3 != 0) {
      in.Fail("POINTS2D needs triples X Y POINT3D_ID, got {} tokens", points.size());
    }
    image.points2D.resize(points.size() / 3);
    for (size_t i = 0; i < image.points2D.size(); ++i) {
      Point2D& point = image.points2D[i];
      point.xy.x() = in.ParseFinite(points[3 * i], "point2D x");
      point.xy.y() = in.ParseFinite(points[3 * i + 1], "point2D y");
      const std::string& id = points[3 * i + 2];
      if (id != "-1") {
        point.point3D_id = in.ParseUnsignedAs<point3D_t>(id, "point3D id");
        if (point.point3D_id == kInvalidPoint3DId) in.Fail("point3D id {} is reserved", id);
      }
    }
    rec->AddImage(std::move(image));
  }
}

void ReadPoints3DText(const std::filesystem::path& path, Reconstruction* rec) {
  LineReader in(path);
  std::string_view line;
  while (in.NextDataLine(&line)) {
    const std::vector<std::string> tokens = SplitWhitespace(line);
    if (tokens.size() < 8 || (tokens.size() - 8) % 2 != 0) {
      in.Fail("expected POINT3D_ID X Y Z R G B ERROR TRACK[] as pairs, got {} tokens",
              tokens.size());
    }
    const auto id = in.ParseUnsignedAs<point3D_t>(tokens[0], "point3D id");
    if (id == kInvalidPoint3DId) in.Fail("point3D id {} is reserved", tokens[0]);
    if (rec->Points3D().contains(id)) in.Fail("point {} appears twice", id);
    Point3D point;
    for (int k = 0; k < 3; ++k) point.xyz[k] = in.ParseFinite(tokens[1 + k], "coordinate");
    for (int k = 0; k < 3; ++k)
      point.color[k] = in.ParseUnsignedAs<uint8_t>(tokens[4 + k], "colour");
    point.error = in.ParseFinite(tokens[7], "error");
    point.track.resize((tokens.size() - 8) / 2);
    for (size_t i = 0; i < point.track.size(); ++i) {
      point.track[i].image_id = in.ParseUnsignedAs<image_t>(tokens[8 + 2 * i], "image id");
      point.track[i].point2D_idx =
          in.ParseUnsignedAs<point2D_t>(tokens[9 + 2 * i], "point2D index");
    }
    rec->InsertPoint3DUnlinked(id, std::move(point));
  }
}

std::string SerializeCamerasText(const Reconstruction& rec, const std::filesystem::path& path) {
  fmt::memory_buffer out;
  fmt::format_to(std::back_inserter(out),
                 "# Camera list with one line of data per camera:\n"
                 "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
                 "# Number of cameras: {}\n",
                 rec.Cameras().size());
  for (const camera_t id : rec.Cameras().InsertionOrder()) {
    const Camera& camera = rec.Cameras().at(id);
    if (!camera.VerifyParams()) {
      ThrowError("{}: camera {} ({}) has {} parameters or non-finite values, expected {}",
                 path.string(), id, camera.ModelName(), camera.params.size(),
                 CameraModelNumParams(camera.model_id));
    }
    fmt::format_to(std::back_inserter(out), "{} {} {} {}", id, camera.ModelName(), camera.width,
                   camera.height);
    for (const double param : camera.params) fmt::format_to(std::back_inserter(out), " {}", param);
    out.push_back('\n');
  }
  return fmt::to_string(out);
}

std::string SerializeImagesText(const Reconstruction& rec, const std::filesystem::path& path) {
  size_t num_observations = 0;
  for (const auto& [id, image] : rec.Images()) num_observations += image.NumPoints3D();
  const double mean_observations =
      rec.Images().empty()
          ? 0.0
          : static_cast<double>(num_observations) / static_cast<double>(rec.Images().size());
  fmt::memory_buffer out;
  fmt::format_to(std::back_inserter(out),
                 "# Image list with two lines of data per image:\n"
                 "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
                 "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
                 "# Number of images: {}, mean observations per image: {}\n",
                 rec.Images().size(), mean_observations);
  for (const image_t id : rec.Images().InsertionOrder()) {
    const Image& image = rec.Images().at(id);
    // COLMAP splits the pose line on blanks, so such a name could not be read back.
    if (image.name.empty() || ContainsWhitespace(image.name)) {
      ThrowError("{}: image {} name '{}' is empty or contains whitespace", path.string(), id,
                 image.name);
    }
    const Eigen::Quaterniond& q = image.cam_from_world.rotation;
    const Eigen::Vector3d& t = image.cam_from_world.translation;
    fmt::format_to(std::back_inserter(out), "{} {} {} {} {} {} {} {} {} {}\n", id, q.w(), q.x(),
                   q.y(), q.z(), t.x(), t.y(), t.z(), image.camera_id, image.name);
    bool first = true;
    for (const Point2D& point : image.points2D) {
      if (!first) out.push_back(' ');
      first = false;
      if (point.HasPoint3D()) {
        fmt::format_to(std::back_inserter(out), "{} {} {}", point.xy.x(), point.xy.y(),
                       point.point3D_id);
      } else {
        fmt::format_to(std::back_inserter(out), "{} {} -1", point.xy.x(), point.xy.y());
      }
    }
    out.push_back('\n');
  }
  return fmt::to_string(out);
}

std::string SerializePoints3DText(const Reconstruction& rec) {
  fmt::memory_buffer out;
  fmt::format_to(std::back_inserter(out),
                 "# 3D point list with one line of data per point:\n"
                 "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
                 "# Number of points: {}, mean track length: {}\n",
                 rec.Points3D().size(), rec.MeanTrackLength());
  for (const point3D_t id : rec.Points3D().InsertionOrder()) {
    const Point3D& p = rec.Points3D().at(id);
    fmt::format_to(std::back_inserter(out), "{} {} {} {} {} {} {} {}", id, p.xyz.x(), p.xyz.y(),
                   p.xyz.z(), int{p.color[0]}, int{p.color[1]}, int{p.color[2]}, p.error);
    for (const TrackElement& el : p.track) {
      fmt::format_to(std::back_inserter(out), " {} {}", el.image_id, el.point2D_idx);
    }
    out.push_back('\n');
  }
  return fmt::to_string(out);
}

}  // namespace

Reconstruction ReadColmapModelText(const std::filesystem::path& dir) {
  Reconstruction rec;
  ReadCamerasText(dir / "cameras.txt", &rec);
  ReadImagesText(dir / "images.txt", &rec);
  ReadPoints3DText(dir / "points3D.txt", &rec);
  rec.Validate(dir.string());
  return rec;
}

void WriteColmapModelText(const Reconstruction& reconstruction, const std::filesystem::path& dir) {
  // Serialise everything first so a bad model throws before any file changes.
  const std::string cameras = SerializeCamerasText(reconstruction, dir / "cameras.txt");
  const std::string images = SerializeImagesText(reconstruction, dir / "images.txt");
  const std::string points = SerializePoints3DText(reconstruction);
  CreateDirectories(dir);
  WriteFileAtomically(dir / "cameras.txt", cameras);
  WriteFileAtomically(dir / "images.txt", images);
  WriteFileAtomically(dir / "points3D.txt", points);
}

}  // namespace densesfm
