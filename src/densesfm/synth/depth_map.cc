#include "densesfm/synth/depth_map.h"

#include <bit>
#include <charconv>
#include <cstring>
#include <string>

#include <fmt/format.h>

#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {

static_assert(std::endian::native == std::endian::little,
              "depth maps are stored little-endian; add byte swapping for this host");

void WriteColmapDepthMap(const std::filesystem::path& path, const cv::Mat& depth) {
  if (depth.type() != CV_32F) ThrowError("{}: depth map must be CV_32F", path.string());
  std::string contents = fmt::format("{}&{}&1&", depth.cols, depth.rows);
  const size_t header_size = contents.size();
  const size_t row_bytes = static_cast<size_t>(depth.cols) * sizeof(float);
  contents.resize(header_size + row_bytes * static_cast<size_t>(depth.rows));
  for (int i = 0; i < depth.rows; ++i) {
    std::memcpy(contents.data() + header_size + row_bytes * static_cast<size_t>(i),
                depth.ptr<float>(i), row_bytes);
  }
  WriteFileAtomically(path, contents);
}

cv::Mat ReadColmapDepthMap(const std::filesystem::path& path) {
  const std::string contents = ReadFileToString(path);
  // Header: three '&'-terminated decimal integers.
  long long values[3] = {0, 0, 0};
  size_t pos = 0;
  for (long long& value : values) {
    const size_t amp = contents.find('&', pos);
    if (amp == std::string::npos || amp == pos || amp - pos > 9) {
      ThrowError("{}: malformed depth-map header (expected \"width&height&channels&\")",
                 path.string());
    }
    const auto [end, ec] = std::from_chars(contents.data() + pos, contents.data() + amp, value);
    if (ec != std::errc() || end != contents.data() + amp || value <= 0) {
      ThrowError("{}: malformed depth-map header (expected \"width&height&channels&\")",
                 path.string());
    }
    pos = amp + 1;
  }
  const long long width = values[0], height = values[1], channels = values[2];
  if (channels != 1) {
    ThrowError("{}: depth map has {} channels, expected 1", path.string(), channels);
  }
  const unsigned long long expected = static_cast<unsigned long long>(width * height) * 4ull;
  if (contents.size() - pos != expected) {
    ThrowError("{}: depth map {}x{} needs {} data bytes but the file has {}", path.string(), width,
               height, expected, contents.size() - pos);
  }
  cv::Mat depth(static_cast<int>(height), static_cast<int>(width), CV_32F);
  std::memcpy(depth.data, contents.data() + pos, expected);
  return depth;
}

}  // namespace densesfm
