#pragma once
// Test-only code: a reader for the COLMAP text models in gt-colmap/ (kept
// here so the GT tests do not depend on io), and writers for small inputs.

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace densesfm::gt_test {

struct TextCamera {
  std::string model;
  uint64_t width = 0, height = 0;
  std::vector<double> params;
};
struct TextImage {
  Eigen::Quaterniond q;
  Eigen::Vector3d t;
  uint32_t camera_id = 0;
};
struct TextModel {
  std::map<uint32_t, TextCamera> cameras;
  std::map<std::string, TextImage> images;  // By name.
};

// Appends the num_bytes low bytes of value, least significant first (npy, zip).
inline void PutLE(std::string* out, uint64_t value, int num_bytes) {
  for (int i = 0; i < num_bytes; ++i) out->push_back(static_cast<char>((value >> (8 * i)) & 0xFF));
}

inline TextModel ReadTextModel(const std::filesystem::path& dir) {
  TextModel model;
  std::ifstream cameras(dir / "cameras.txt");
  std::string line;
  while (std::getline(cameras, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    uint32_t id;
    TextCamera camera;
    s >> id >> camera.model >> camera.width >> camera.height;
    double p;
    while (s >> p) camera.params.push_back(p);
    model.cameras[id] = camera;
  }
  std::ifstream images(dir / "images.txt");
  bool pose_line = true;
  while (std::getline(images, line)) {
    if (!line.empty() && line[0] == '#') continue;
    if (pose_line) {
      if (line.empty()) continue;
      std::istringstream s(line);
      uint32_t id;
      double qw, qx, qy, qz;
      TextImage image;
      std::string name;
      s >> id >> qw >> qx >> qy >> qz >> image.t.x() >> image.t.y() >> image.t.z() >>
          image.camera_id >> name;
      image.q = Eigen::Quaterniond(qw, qx, qy, qz);
      model.images[name] = image;
    }
    pose_line = !pose_line;
  }
  return model;
}

inline void WriteText(const std::filesystem::path& path, const std::string& text) {
  std::filesystem::create_directories(path.parent_path());
  std::ofstream(path, std::ios::binary) << text;
}

// A PNG signature plus IHDR: all ReadImageSize looks at.
inline void WritePngHeader(const std::filesystem::path& path, uint32_t width, uint32_t height) {
  std::string bytes = "\x89PNG\r\n\x1a\n";
  bytes += std::string("\0\0\0\x0d", 4) + "IHDR";
  for (uint32_t v : {width, height}) {
    for (int shift = 24; shift >= 0; shift -= 8) bytes += static_cast<char>((v >> shift) & 0xFF);
  }
  bytes += std::string("\x08\x02\0\0\0", 5);
  WriteText(path, bytes);
}

}  // namespace densesfm::gt_test
