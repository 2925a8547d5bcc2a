// Writes the seed corpora fuzz/corpus/<target>/ with the project's own writers,
// so the seeds are valid by construction and can be regenerated after a format
// change:  make_seeds OUTPUT_DIR
#include <zlib.h>

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "densesfm/io/colmap_model.h"
#include "densesfm/io/ply.h"
#include "densesfm/matching/match_store.h"
#include "fuzz_util.h"

namespace fs = std::filesystem;
using namespace densesfm;
using densesfm::fuzz::ReadBytes;
using densesfm::fuzz::WriteBytes;

namespace {

void Seed(const fs::path& root, const std::string& target, const std::string& name,
          const std::string& bytes) {
  fs::create_directories(root / target);
  WriteBytes(root / target / name, bytes);
}

// A small JPEG stream as OpenCV writes it: baseline or progressive, with
// restart markers.
std::string Jpeg(bool progressive) {
  cv::Mat image(16, 24, CV_8UC3);
  cv::randu(image, cv::Scalar::all(0), cv::Scalar::all(255));
  std::vector<int> params = {cv::IMWRITE_JPEG_QUALITY, 50, cv::IMWRITE_JPEG_RST_INTERVAL, 1};
  if (progressive) params.insert(params.end(), {cv::IMWRITE_JPEG_PROGRESSIVE, 1});
  std::vector<uchar> bytes;
  cv::imencode(".jpg", image, bytes, params);
  return std::string(bytes.begin(), bytes.end());
}

// Selector byte + content, the input layout of the multi-file targets.
std::string Sel(int selector, const std::string& content) {
  return std::string(1, static_cast<char>(selector)) + content;
}

void PutLE(std::string* out, uint64_t value, int num_bytes) {
  for (int i = 0; i < num_bytes; ++i) out->push_back(static_cast<char>((value >> (8 * i)) & 0xFF));
}

// A version 1.0 .npy of a 4x4 float64 matrix (header padded to 64 bytes as numpy does).
std::string Npy4x4(const double (&m)[16]) {
  std::string header = "{'descr': '<f8', 'fortran_order': False, 'shape': (4, 4), }";
  while ((10 + header.size() + 1) % 64 != 0) header += ' ';
  header += '\n';
  std::string bytes("\x93NUMPY\x01\x00", 8);
  PutLE(&bytes, header.size(), 2);
  bytes += header;
  bytes.append(reinterpret_cast<const char*>(m), sizeof(m));
  return bytes;
}

// A zip with stored entries, the layout numpy.savez writes.
std::string StoredZip(const std::vector<std::pair<std::string, std::string>>& entries) {
  std::string out, central;
  for (const auto& [name, data] : entries) {
    const uint32_t crc = static_cast<uint32_t>(
        crc32(0L, reinterpret_cast<const Bytef*>(data.data()), static_cast<uInt>(data.size())));
    const uint64_t offset = out.size();
    for (std::string* s : {&out, &central}) {
      const bool is_central = s == &central;
      PutLE(s, is_central ? 0x02014b50 : 0x04034b50, 4);
      if (is_central) PutLE(s, 20, 2);  // Version made by.
      PutLE(s, 20, 2);                  // Version needed.
      PutLE(s, 0, 2);                   // Flags.
      PutLE(s, 0, 2);                   // Method: stored.
      PutLE(s, 0, 4);                   // Time and date.
      PutLE(s, crc, 4);
      PutLE(s, data.size(), 4);
      PutLE(s, data.size(), 4);
      PutLE(s, name.size(), 2);
      PutLE(s, 0, 2);  // Extra field length.
      if (is_central) {
        PutLE(s, 0, 2);  // Comment length.
        PutLE(s, 0, 2);  // Disk number.
        PutLE(s, 0, 2);  // Internal attributes.
        PutLE(s, 0, 4);  // External attributes.
        PutLE(s, offset, 4);
      }
      *s += name;
    }
    out += data;
  }
  const uint64_t cd_offset = out.size();
  out += central;
  PutLE(&out, 0x06054b50, 4);
  PutLE(&out, 0, 4);
  PutLE(&out, entries.size(), 2);
  PutLE(&out, entries.size(), 2);
  PutLE(&out, central.size(), 4);
  PutLE(&out, cd_offset, 4);
  PutLE(&out, 0, 2);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_seeds OUTPUT_DIR\n");
    return 2;
  }
  const fs::path root = argv[1];
  const fs::path tmp = fuzz::ScratchDir();

  // COLMAP models: the small test model as text, and as binary via the writer.
  const std::string text_files[3] = {fuzz::kCamerasTxt, fuzz::kImagesTxt, fuzz::kPoints3DTxt};
  fs::create_directories(tmp / "text");
  const char* names[3] = {"cameras", "images", "points3D"};
  for (int i = 0; i < 3; ++i) {
    WriteBytes(tmp / "text" / (std::string(names[i]) + ".txt"), text_files[i]);
    Seed(root, "fuzz_colmap_text", names[i], Sel(i, text_files[i]));
  }
  const Reconstruction model = ReadColmapModelText(tmp / "text");
  WriteColmapModelBinary(model, tmp / "bin");
  for (int i = 0; i < 3; ++i) {
    Seed(root, "fuzz_colmap_binary", names[i],
         Sel(i, ReadBytes(tmp / "bin" / (std::string(names[i]) + ".bin"))));
  }

  // PLY: the model's points in both encodings, with normals in one of them.
  PointCloud cloud = PointCloudFromReconstruction(model);
  WritePly(tmp / "a.ply", cloud, PlyFormat::kAscii);
  Seed(root, "fuzz_ply", "ascii", ReadBytes(tmp / "a.ply"));
  cloud.normals.assign(cloud.points.size(), Eigen::Vector3d(0, 0, 1));
  WritePly(tmp / "b.ply", cloud, PlyFormat::kBinaryLittleEndian, /*double_precision=*/true);
  Seed(root, "fuzz_ply", "binary_double_normals", ReadBytes(tmp / "b.ply"));

  // Match store: a matched pair and a failed pair.
  PairMatches pair{"left.png",
                   "right.png",
                   "",
                   {{1.5f, 2.5f, 3.5f, 4.5f, 0.9f}, {10.f, 20.f, 30.f, 40.f, 0.6f}}};
  WritePairMatchesFile(tmp / "ok.bin", pair);
  Seed(root, "fuzz_match_store", "ok", ReadBytes(tmp / "ok.bin"));
  pair.failure = "too few inliers";
  pair.matches.clear();
  WritePairMatchesFile(tmp / "failed.bin", pair);
  Seed(root, "fuzz_match_store", "failed", ReadBytes(tmp / "failed.bin"));

  // Text GT formats (layouts as in gt/formats_test.cc).
  Seed(root, "fuzz_gt_text", "strecha",
       Sel(0, "800 0 321.5\n0 808 239.25\n0 0 1\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n0.5 -1 2\n640 480\n"));
  Seed(root, "fuzz_gt_text", "middlebury",
       Sel(1,
           "2\nimg0.png 800 0 320 0 808 240 0 0 1 1 0 0 0 1 0 0 0 1 0 0 0\n"
           "img1.png 800 0 320 0 808 240 0 0 1 0 0 1 0 1 0 -1 0 0 0.5 0 1\n"));
  Seed(root, "fuzz_gt_text", "projmatrix", Sel(2, "800 0 320 100\n0 808 240 -50\n0 0 1 2\n"));

  Seed(root, "fuzz_gt_nerf", "angle",
       R"({"camera_angle_x": 0.69, "frames": [{"file_path": "./train/r_0", "transform_matrix":
         [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}]})");
  Seed(root, "fuzz_gt_nerf", "explicit",
       R"({"fl_x": 500, "fl_y": 510, "cx": 100.5, "cy": 80, "w": 200, "h": 160, "frames":
         [{"file_path": "a.jpg", "transform_matrix":
         [[0, 0, 1, 5], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]]}]})");

  const double world[16] = {800, 0, 320, 100, 0, 808, 240, -50, 0, 0, 1, 2, 0, 0, 0, 1};
  const double scale[16] = {2, 0, 0, 0.1, 0, 2, 0, 0.2, 0, 0, 2, 0.3, 0, 0, 0, 1};
  Seed(root, "fuzz_gt_npz", "npy", Sel(0, Npy4x4(world)));
  Seed(root, "fuzz_gt_npz", "dtu",
       Sel(1, StoredZip({{"world_mat_0.npy", Npy4x4(world)}, {"scale_mat_0.npy", Npy4x4(scale)}})));

  Seed(root, "fuzz_jpeg_structure", "baseline", Jpeg(false));
  Seed(root, "fuzz_jpeg_structure", "progressive", Jpeg(true));

  return 0;
}
