#include "densesfm/util/jpeg_structure.h"

#include <cstddef>
#include <cstdint>

#include "densesfm/util/string_util.h"

namespace densesfm {
namespace {

constexpr uint8_t kMarkerStart = 0xFF;
constexpr uint8_t kStartOfImage = 0xD8;
constexpr uint8_t kEndOfImage = 0xD9;
constexpr uint8_t kStartOfScan = 0xDA;

// Markers without a length field: TEM and the restart markers RST0-7.
bool IsStandalone(uint8_t marker) { return marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7); }

}  // namespace

bool HasJpegExtension(std::string_view file_name) {
  const std::string lower = ToLower(file_name);
  return EndsWith(lower, ".jpg") || EndsWith(lower, ".jpeg");
}

std::optional<std::string> JpegStructureProblem(std::string_view bytes) {
  const auto at = [&](size_t i) { return static_cast<uint8_t>(bytes[i]); };
  const size_t size = bytes.size();
  if (size < 4 || at(0) != kMarkerStart || at(1) != kStartOfImage) {
    return "not a JPEG stream (no start-of-image marker)";
  }
  size_t pos = 2;
  bool seen_scan = false;
  while (pos < size) {
    if (at(pos) != kMarkerStart) return "corrupt: data where a marker should be";
    while (pos < size && at(pos) == kMarkerStart) ++pos;  // Fill bytes.
    if (pos >= size) break;
    const uint8_t marker = at(pos++);
    if (marker == kEndOfImage) {
      if (!seen_scan) return "corrupt: no compressed image data";
      return std::nullopt;
    }
    if (IsStandalone(marker)) continue;
    if (pos + 2 > size) break;
    const size_t length = (size_t{at(pos)} << 8) | at(pos + 1);
    if (length < 2) return "corrupt: invalid segment length";
    if (pos + length > size) break;
    pos += length;
    if (marker != kStartOfScan) continue;
    // Entropy-coded data: 0xFF is followed by 0x00 (a stuffed byte), a
    // restart marker, more fill, or the next marker.
    seen_scan = true;
    for (;;) {
      while (pos < size && at(pos) != kMarkerStart) ++pos;
      if (pos + 1 >= size) return "truncated: ends inside compressed data";
      const uint8_t next = at(pos + 1);
      if (next == 0x00 || (next >= 0xD0 && next <= 0xD7)) {
        pos += 2;
      } else if (next == kMarkerStart) {
        ++pos;
      } else {
        break;  // A marker: the outer loop reads it.
      }
    }
  }
  return seen_scan ? "truncated: no end-of-image marker"
                   : "truncated: ends before the compressed image data";
}

}  // namespace densesfm
