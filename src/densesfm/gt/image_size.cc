#include "densesfm/gt/image_size.h"

#include <fstream>
#include <string>

#include "densesfm/util/error.h"
#include "densesfm/util/string_util.h"

namespace densesfm {
namespace {

uint32_t BigEndian32(const unsigned char* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | p[3];
}
uint32_t BigEndian16(const unsigned char* p) { return (uint32_t{p[0]} << 8) | p[1]; }

}  // namespace

bool IsImageFileName(const std::filesystem::path& path) {
  const std::string ext = ToLower(path.extension().string());
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg";
}

ImageSize ReadImageSize(const std::filesystem::path& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) ThrowError("{}: cannot open image", path.string());
  unsigned char head[24] = {};
  file.read(reinterpret_cast<char*>(head), sizeof(head));
  const auto got = file.gcount();
  static constexpr unsigned char kPngMagic[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (got >= 24 && std::equal(kPngMagic, kPngMagic + 8, head)) {
    // The first chunk must be IHDR: width and height as big-endian uint32.
    if (std::string(reinterpret_cast<char*>(head + 12), 4) != "IHDR") {
      ThrowError("{}: PNG without IHDR chunk", path.string());
    }
    const ImageSize size{BigEndian32(head + 16), BigEndian32(head + 20)};
    if (size.width == 0 || size.height == 0) ThrowError("{}: PNG has zero size", path.string());
    return size;
  }
  if (got >= 2 && head[0] == 0xFF && head[1] == 0xD8) {
    // Walk the marker segments up to the first start-of-frame (SOF0..SOF15
    // except DHT, JPG and DAC), which holds height then width.
    file.clear();
    file.seekg(2);
    while (file) {
      unsigned char marker[2];
      file.read(reinterpret_cast<char*>(marker), 2);
      if (!file || marker[0] != 0xFF) break;
      while (marker[1] == 0xFF && file) file.read(reinterpret_cast<char*>(marker + 1), 1);
      const unsigned char m = marker[1];
      if (m == 0xD8 || m == 0x01 || (m >= 0xD0 && m <= 0xD7)) continue;  // No length.
      unsigned char len_bytes[2];
      file.read(reinterpret_cast<char*>(len_bytes), 2);
      if (!file) break;
      const uint32_t length = BigEndian16(len_bytes);
      if (length < 2) break;
      if (m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC) {
        unsigned char sof[5];
        file.read(reinterpret_cast<char*>(sof), 5);
        if (!file) break;
        const ImageSize size{BigEndian16(sof + 3), BigEndian16(sof + 1)};
        if (size.width == 0 || size.height == 0) {
          ThrowError("{}: JPEG has zero size", path.string());
        }
        return size;
      }
      if (m == 0xD9 || m == 0xDA) break;  // End of image / scan before any frame.
      file.seekg(length - 2, std::ios::cur);
    }
    ThrowError("{}: JPEG without a frame header", path.string());
  }
  ThrowError("{}: not a PNG or JPEG image", path.string());
}

}  // namespace densesfm
