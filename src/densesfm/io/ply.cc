// PLY (Turk 1994): an ASCII header declaring elements and typed properties,
// then the element data as ASCII lines or packed little-endian records. The
// "vertex" element is interpreted, and for meshes the "face" element's vertex
// index lists; other elements are skipped. A point cloud read stops after the
// vertices.

#include "densesfm/io/ply.h"

#include <array>
#include <cmath>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "densesfm/io/binary_stream.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/string_util.h"

namespace densesfm {
namespace {

using io_detail::BinaryReader;

enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

std::optional<PlyType> PlyTypeFromName(std::string_view name) {
  if (name == "char" || name == "int8") return PlyType::kInt8;
  if (name == "uchar" || name == "uint8") return PlyType::kUint8;
  if (name == "short" || name == "int16") return PlyType::kInt16;
  if (name == "ushort" || name == "uint16") return PlyType::kUint16;
  if (name == "int" || name == "int32") return PlyType::kInt32;
  if (name == "uint" || name == "uint32") return PlyType::kUint32;
  if (name == "float" || name == "float32") return PlyType::kFloat32;
  if (name == "double" || name == "float64") return PlyType::kFloat64;
  return std::nullopt;
}

size_t PlyTypeSize(PlyType type) {
  switch (type) {
    case PlyType::kInt8:
    case PlyType::kUint8: return 1;
    case PlyType::kInt16:
    case PlyType::kUint16: return 2;
    case PlyType::kInt32:
    case PlyType::kUint32:
    case PlyType::kFloat32: return 4;
    case PlyType::kFloat64: return 8;
  }
  return 0;
}

double ReadScalar(BinaryReader& in, PlyType type) {
  switch (type) {
    case PlyType::kInt8: return in.Read<int8_t>("vertex data");
    case PlyType::kUint8: return in.Read<uint8_t>("vertex data");
    case PlyType::kInt16: return in.Read<int16_t>("vertex data");
    case PlyType::kUint16: return in.Read<uint16_t>("vertex data");
    case PlyType::kInt32: return in.Read<int32_t>("vertex data");
    case PlyType::kUint32: return in.Read<uint32_t>("vertex data");
    case PlyType::kFloat32: return in.Read<float>("vertex data");
    case PlyType::kFloat64: return in.Read<double>("vertex data");
  }
  return 0.0;
}

struct PlyProperty {
  std::string name;
  PlyType type = PlyType::kFloat32;  // Item type for lists.
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> properties;

  // Smallest record size (lists count as empty); bounds counts by file size.
  size_t MinBinaryBytes() const {
    size_t bytes = 0;
    for (const PlyProperty& p : properties) bytes += PlyTypeSize(p.is_list ? p.count_type : p.type);
    return bytes;
  }
};

struct PlyHeader {
  bool binary = false;
  std::vector<PlyElement> elements;
  size_t body_offset = 0;
  size_t num_lines = 0;  // Header lines, for ASCII body line numbers.
};

PlyHeader ParseHeader(const std::string& data, const std::filesystem::path& path) {
  PlyHeader header;
  bool have_format = false;
  size_t pos = 0;
  size_t line_number = 0;
  const auto fail = [&](std::string_view problem) {
    ThrowError("{}:{}: bad PLY header: {}", path.string(), line_number, problem);
  };
  while (true) {
    const size_t end = data.find('\n', pos);
    if (end == std::string::npos) {
      ThrowError("{}: bad PLY header: no end_header line", path.string());
    }
    const std::string_view line = Trim(std::string_view(data).substr(pos, end - pos));
    pos = end + 1;
    ++line_number;
    const std::vector<std::string> tokens = SplitWhitespace(line);
    if (line_number == 1) {
      if (line != "ply") fail("the file does not start with 'ply'");
      continue;
    }
    if (tokens.empty()) continue;
    const std::string& keyword = tokens[0];
    if (keyword == "comment" || keyword == "obj_info") continue;
    if (keyword == "end_header") break;
    if (keyword == "format") {
      if (tokens.size() != 3) fail("expected 'format <type> 1.0'");
      if (tokens[1] == "ascii") {
        header.binary = false;
      } else if (tokens[1] == "binary_little_endian") {
        header.binary = true;
      } else if (tokens[1] == "binary_big_endian") {
        fail("binary_big_endian is not supported");
      } else {
        fail(fmt::format("unknown format '{}'", tokens[1]));
      }
      have_format = true;
    } else if (keyword == "element") {
      if (tokens.size() != 3) fail("expected 'element <name> <count>'");
      const auto count = ParseUnsigned(tokens[2]);
      if (!count) fail(fmt::format("element count '{}' is not an integer", tokens[2]));
      header.elements.push_back({tokens[1], *count, {}});
    } else if (keyword == "property") {
      if (header.elements.empty()) fail("property before any element");
      PlyProperty property;
      if (tokens.size() == 5 && tokens[1] == "list") {
        const auto count_type = PlyTypeFromName(tokens[2]);
        const auto item_type = PlyTypeFromName(tokens[3]);
        if (!count_type || !item_type) fail("unknown list property type");
        if (*count_type == PlyType::kFloat32 || *count_type == PlyType::kFloat64) {
          fail("list count type must be an integer type");
        }
        property = {tokens[4], *item_type, true, *count_type};
      } else if (tokens.size() == 3) {
        const auto type = PlyTypeFromName(tokens[1]);
        if (!type) fail(fmt::format("unknown property type '{}'", tokens[1]));
        property = {tokens[2], *type, false, PlyType::kUint8};
      } else {
        fail("expected 'property <type> <name>' or 'property list <type> <type> <name>'");
      }
      header.elements.back().properties.push_back(property);
    } else {
      fail(fmt::format("unknown keyword '{}'", keyword));
    }
  }
  if (!have_format) ThrowError("{}: bad PLY header: no format line", path.string());
  header.body_offset = pos;
  header.num_lines = line_number;
  return header;
}

// Where each vertex attribute lives in the vertex element's property list.
struct VertexLayout {
  std::array<int, 3> xyz{-1, -1, -1};
  std::array<int, 3> rgb{-1, -1, -1};
  std::array<int, 3> normal{-1, -1, -1};
};

VertexLayout FindVertexLayout(const PlyElement& vertex, const std::filesystem::path& path) {
  VertexLayout layout;
  const auto find = [&](std::initializer_list<const char*> names, bool uchar_only) {
    for (size_t i = 0; i < vertex.properties.size(); ++i) {
      const PlyProperty& p = vertex.properties[i];
      if (p.is_list || (uchar_only && p.type != PlyType::kUint8)) continue;
      for (const char* name : names) {
        if (p.name == name) return static_cast<int>(i);
      }
    }
    return -1;
  };
  layout.xyz = {find({"x"}, false), find({"y"}, false), find({"z"}, false)};
  for (int k = 0; k < 3; ++k) {
    if (layout.xyz[k] < 0) {
      ThrowError("{}: vertex element has no scalar property '{}'", path.string(), "xyz"[k]);
    }
  }
  layout.rgb = {find({"red", "diffuse_red"}, true), find({"green", "diffuse_green"}, true),
                find({"blue", "diffuse_blue"}, true)};
  layout.normal = {find({"nx"}, false), find({"ny"}, false), find({"nz"}, false)};
  // A partial colour or normal triple is not usable: ignore it.
  const auto complete = [](const std::array<int, 3>& idx) {
    return idx[0] >= 0 && idx[1] >= 0 && idx[2] >= 0;
  };
  if (!complete(layout.rgb)) layout.rgb = {-1, -1, -1};
  if (!complete(layout.normal)) layout.normal = {-1, -1, -1};
  return layout;
}

void StoreVertex(const VertexLayout& layout, const std::vector<double>& values, PointCloud* cloud) {
  cloud->points.emplace_back(values[layout.xyz[0]], values[layout.xyz[1]], values[layout.xyz[2]]);
  if (layout.rgb[0] >= 0) {
    cloud->colors.emplace_back(static_cast<uint8_t>(values[layout.rgb[0]]),
                               static_cast<uint8_t>(values[layout.rgb[1]]),
                               static_cast<uint8_t>(values[layout.rgb[2]]));
  }
  if (layout.normal[0] >= 0) {
    cloud->normals.emplace_back(values[layout.normal[0]], values[layout.normal[1]],
                                values[layout.normal[2]]);
  }
}

void CheckCountFits(const PlyElement& element, size_t remaining, size_t min_record_bytes,
                    const std::filesystem::path& path) {
  if (min_record_bytes > 0 && element.count > remaining / min_record_bytes) {
    ThrowError("{}: {} count {} is too large for the {} bytes of data in the file", path.string(),
               element.name, element.count, remaining);
  }
}

// Index of the face element's vertex index list, or -1.
int FindFaceIndexList(const PlyElement& face) {
  for (size_t i = 0; i < face.properties.size(); ++i) {
    const PlyProperty& p = face.properties[i];
    if (p.is_list && (p.name == "vertex_indices" || p.name == "vertex_index")) {
      return static_cast<int>(i);
    }
  }
  return -1;
}

// Fan-triangulates one polygon of a face record into `triangles`.
void StorePolygon(const std::vector<int64_t>& polygon, const std::filesystem::path& path,
                  std::vector<Eigen::Vector3i>* triangles) {
  if (polygon.size() < 3) {
    ThrowError("{}: a face has {} vertices (needs at least 3)", path.string(), polygon.size());
  }
  for (size_t k = 1; k + 1 < polygon.size(); ++k) {
    triangles->emplace_back(static_cast<int>(polygon[0]), static_cast<int>(polygon[k]),
                            static_cast<int>(polygon[k + 1]));
  }
}

// Reads the elements; faces are stored only when `triangles` is given.
void ReadBinaryBody(std::string data, const PlyHeader& header, const std::filesystem::path& path,
                    PointCloud* cloud, std::vector<Eigen::Vector3i>* triangles) {
  BinaryReader in(std::move(data), path);
  in.Skip(header.body_offset, "header");
  std::vector<int64_t> polygon;
  for (const PlyElement& element : header.elements) {
    const size_t min_bytes = element.MinBinaryBytes();
    CheckCountFits(element, in.Remaining(), min_bytes, path);
    if (min_bytes == 0) continue;  // No properties: records take no bytes.
    const bool is_vertex = element.name == "vertex";
    const int face_list =
        triangles != nullptr && element.name == "face" ? FindFaceIndexList(element) : -1;
    VertexLayout layout;
    std::vector<double> values(element.properties.size(), 0.0);
    if (is_vertex) {
      layout = FindVertexLayout(element, path);
      cloud->points.reserve(element.count);
    }
    for (uint64_t row = 0; row < element.count; ++row) {
      for (size_t i = 0; i < element.properties.size(); ++i) {
        const PlyProperty& p = element.properties[i];
        if (!p.is_list) {
          values[i] = ReadScalar(in, p.type);
          continue;
        }
        const double n = ReadScalar(in, p.count_type);
        if (n < 0)
          ThrowError("{}: negative list length in element {}", path.string(), element.name);
        const auto items = static_cast<uint64_t>(n);
        if (items > in.Remaining() / PlyTypeSize(p.type)) in.Require(in.Remaining() + 1, "list");
        if (static_cast<int>(i) != face_list) {
          in.Skip(items * PlyTypeSize(p.type), "list");
          continue;
        }
        polygon.clear();
        for (uint64_t k = 0; k < items; ++k) {
          const double index = ReadScalar(in, p.type);
          if (!(index >= 0.0 && index < 2147483648.0) || index != std::floor(index)) {
            ThrowError("{}: vertex index {} of a face is not a valid index", path.string(), index);
          }
          polygon.push_back(static_cast<int64_t>(index));
        }
        StorePolygon(polygon, path, triangles);
      }
      if (is_vertex) StoreVertex(layout, values, cloud);
    }
    if (is_vertex && triangles == nullptr) return;
  }
}

void ReadAsciiBody(const std::string& data, const PlyHeader& header,
                   const std::filesystem::path& path, PointCloud* cloud,
                   std::vector<Eigen::Vector3i>* triangles) {
  std::vector<int64_t> polygon;
  size_t pos = header.body_offset;
  size_t line_number = header.num_lines;
  std::vector<std::string> tokens;
  const auto next_line = [&](const PlyElement& element, uint64_t row) {
    while (pos < data.size()) {
      size_t end = data.find('\n', pos);
      if (end == std::string::npos) end = data.size();
      tokens = SplitWhitespace(std::string_view(data).substr(pos, end - pos));
      pos = end + 1;
      ++line_number;
      if (!tokens.empty()) return;
    }
    ThrowError("{}: truncated: file ends after {} of {} {} records", path.string(), row,
               element.count, element.name);
  };
  for (const PlyElement& element : header.elements) {
    if (element.properties.empty()) continue;
    // Every value takes at least one character; this bounds the reservation.
    CheckCountFits(element, data.size() - std::min(pos, data.size()), element.properties.size(),
                   path);
    const bool is_vertex = element.name == "vertex";
    const int face_list =
        triangles != nullptr && element.name == "face" ? FindFaceIndexList(element) : -1;
    VertexLayout layout;
    std::vector<double> values(element.properties.size(), 0.0);
    if (is_vertex) {
      layout = FindVertexLayout(element, path);
      cloud->points.reserve(element.count);
    }
    for (uint64_t row = 0; row < element.count; ++row) {
      next_line(element, row);
      size_t t = 0;
      const auto take = [&]() -> const std::string& {
        if (t >= tokens.size()) {
          ThrowError("{}:{}: too few values for a {} record", path.string(), line_number,
                     element.name);
        }
        return tokens[t++];
      };
      for (size_t i = 0; i < element.properties.size(); ++i) {
        const PlyProperty& p = element.properties[i];
        if (p.is_list) {
          const std::string& token = take();
          const auto n = ParseUnsigned(token);
          if (!n) {
            ThrowError("{}:{}: list length '{}' is not an integer", path.string(), line_number,
                       token);
          }
          if (*n > tokens.size() - t) {
            ThrowError("{}:{}: too few values for a {} record", path.string(), line_number,
                       element.name);
          }
          if (static_cast<int>(i) == face_list) {
            polygon.clear();
            for (size_t k = 0; k < *n; ++k) {
              const auto index = ParseUnsigned(tokens[t + k]);
              if (!index || *index > 2147483647ULL) {
                ThrowError("{}:{}: vertex index '{}' is not a valid index", path.string(),
                           line_number, tokens[t + k]);
              }
              polygon.push_back(static_cast<int64_t>(*index));
            }
            StorePolygon(polygon, path, triangles);
          }
          t += *n;
          continue;
        }
        const std::string& token = take();
        const auto value = ParseDouble(token);
        if (!value) {
          ThrowError("{}:{}: value '{}' of property {} is not a finite number", path.string(),
                     line_number, token, p.name);
        }
        if (p.type == PlyType::kUint8 &&
            (*value < 0 || *value > 255 || *value != std::floor(*value))) {
          ThrowError("{}:{}: value '{}' of uchar property {} is out of range", path.string(),
                     line_number, token, p.name);
        }
        values[i] = *value;
      }
      if (t != tokens.size()) {
        ThrowError("{}:{}: {} values for a {} record, expected {}", path.string(), line_number,
                   tokens.size(), element.name, t);
      }
      if (is_vertex) StoreVertex(layout, values, cloud);
    }
    if (is_vertex && triangles == nullptr) return;
  }
}

// Reads the header and body; faces only when `triangles` is given.
PointCloud ReadPlyElements(const std::filesystem::path& path,
                           std::vector<Eigen::Vector3i>* triangles) {
  std::string data = io_detail::ReadBinaryFile(path);
  const PlyHeader header = ParseHeader(data, path);
  bool has_vertex = false;
  for (const PlyElement& element : header.elements) has_vertex |= element.name == "vertex";
  if (!has_vertex) ThrowError("{}: bad PLY header: no vertex element", path.string());
  PointCloud cloud;
  if (header.binary) {
    ReadBinaryBody(std::move(data), header, path, &cloud, triangles);
  } else {
    ReadAsciiBody(data, header, path, &cloud, triangles);
  }
  return cloud;
}

}  // namespace

PointCloud ReadPly(const std::filesystem::path& path) { return ReadPlyElements(path, nullptr); }

TriangleMesh ReadPlyMesh(const std::filesystem::path& path) {
  TriangleMesh mesh;
  mesh.vertices = ReadPlyElements(path, &mesh.triangles).points;
  if (mesh.triangles.empty()) ThrowError("{}: the mesh has no faces", path.string());
  const auto num_vertices = static_cast<int64_t>(mesh.vertices.size());
  for (const Eigen::Vector3i& triangle : mesh.triangles) {
    for (int k = 0; k < 3; ++k) {
      if (triangle[k] < 0 || triangle[k] >= num_vertices) {
        ThrowError("{}: a face refers to vertex {} of {}", path.string(), triangle[k],
                   num_vertices);
      }
    }
  }
  return mesh;
}

void WritePly(const std::filesystem::path& path, const PointCloud& cloud, PlyFormat format,
              bool double_precision) {
  const size_t n = cloud.points.size();
  if (!cloud.colors.empty() && cloud.colors.size() != n) {
    ThrowError("{}: {} colours for {} points", path.string(), cloud.colors.size(), n);
  }
  if (!cloud.normals.empty() && cloud.normals.size() != n) {
    ThrowError("{}: {} normals for {} points", path.string(), cloud.normals.size(), n);
  }
  const bool binary = format == PlyFormat::kBinaryLittleEndian;
  const char* real = double_precision ? "double" : "float";
  fmt::memory_buffer out;
  auto it = std::back_inserter(out);
  fmt::format_to(it, "ply\nformat {} 1.0\ncomment written by densesfm\nelement vertex {}\n",
                 binary ? "binary_little_endian" : "ascii", n);
  fmt::format_to(it, "property {0} x\nproperty {0} y\nproperty {0} z\n", real);
  if (!cloud.normals.empty()) {
    fmt::format_to(it, "property {0} nx\nproperty {0} ny\nproperty {0} nz\n", real);
  }
  if (!cloud.colors.empty()) {
    fmt::format_to(it, "property uchar red\nproperty uchar green\nproperty uchar blue\n");
  }
  fmt::format_to(it, "end_header\n");
  std::string contents = fmt::to_string(out);

  io_detail::BinaryWriter body;
  fmt::memory_buffer text;
  const auto put_real = [&](double value) {
    if (binary) {
      if (double_precision) {
        body.Write<double>(value);
      } else {
        body.Write<float>(static_cast<float>(value));
      }
    } else if (double_precision) {
      fmt::format_to(std::back_inserter(text), "{} ", value);
    } else {
      fmt::format_to(std::back_inserter(text), "{} ", static_cast<float>(value));
    }
  };
  for (size_t i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) put_real(cloud.points[i][k]);
    if (!cloud.normals.empty()) {
      for (int k = 0; k < 3; ++k) put_real(cloud.normals[i][k]);
    }
    if (!cloud.colors.empty()) {
      for (int k = 0; k < 3; ++k) {
        if (binary) {
          body.Write<uint8_t>(cloud.colors[i][k]);
        } else {
          fmt::format_to(std::back_inserter(text), "{} ", int{cloud.colors[i][k]});
        }
      }
    }
    if (!binary) text[text.size() - 1] = '\n';  // Replace the trailing blank.
  }
  contents += binary ? body.buffer() : fmt::to_string(text);
  WriteFileAtomically(path, contents);
}

PointCloud PointCloudFromReconstruction(const Reconstruction& reconstruction) {
  PointCloud cloud;
  const std::vector<point3D_t> ids = reconstruction.Points3D().InsertionOrder();
  cloud.points.reserve(ids.size());
  cloud.colors.reserve(ids.size());
  for (const point3D_t id : ids) {
    const Point3D& point = reconstruction.Points3D().at(id);
    cloud.points.push_back(point.xyz);
    cloud.colors.push_back(point.color);
  }
  return cloud;
}

}  // namespace densesfm
