#include "densesfm/pipeline/exif_focal.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <exception>
#include <mutex>

#include <exiv2/exiv2.hpp>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "densesfm/util/string_util.h"

namespace densesfm {
namespace {

// Exiv2 prints its warnings about odd metadata to stderr; they go to the
// debug log instead, since the caller reports what matters (the fallback).
void ExifLogToDebug(int /*level*/, const char* message) {
  std::string text = message;
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.pop_back();
  spdlog::debug("exiv2: {}", text);
}

void InstallExifLogHandler() {
  static std::once_flag once;
  std::call_once(once, [] {
    Exiv2::LogMsg::setLevel(Exiv2::LogMsg::warn);
    Exiv2::LogMsg::setHandler(ExifLogToDebug);
  });
}

// Printable ASCII, other bytes as '?': EXIF strings are arbitrary bytes, and
// they end up in JSON files, which must be valid UTF-8.
std::string ExifPrintable(std::string_view text) {
  std::string out;
  for (const char c : text) {
    const auto u = static_cast<unsigned char>(c);
    if (u == 0) continue;  // Make and Model are often padded with NULs.
    out += u >= 0x20 && u < 0x7F ? c : '?';
  }
  return std::string(Trim(out));
}

std::string ExifTagText(const Exiv2::ExifData& exif, const char* key) {
  const auto it = exif.findKey(Exiv2::ExifKey(key));
  if (it == exif.end()) return {};
  return ExifPrintable(it->toString());
}

// The tag's first value as a number; 0 when absent or not a finite number
// (a rational 0/0 is NaN).
double ExifTagNumber(const Exiv2::ExifData& exif, const char* key) {
  const auto it = exif.findKey(Exiv2::ExifKey(key));
  if (it == exif.end() || it->count() == 0) return 0.0;
  const double value = static_cast<double>(it->toFloat(0));
  return std::isfinite(value) ? value : 0.0;
}

}  // namespace

const char* FocalSourceName(FocalSource source) {
  switch (source) {
    case FocalSource::kExif35mm: return "exif-35mm";
    case FocalSource::kExifSensorTable: return "exif-mm+sensor-table";
    case FocalSource::kDefault: return "default";
    case FocalSource::kCameraParams: return "camera-params";
  }
  return "default";
}

ExifFocalTags ReadExifFocalTags(std::string_view bytes) {
  InstallExifLogHandler();
  ExifFocalTags tags;
  if (bytes.empty()) return tags;
  const auto* data = reinterpret_cast<const Exiv2::byte*>(bytes.data());
  const auto size = static_cast<long>(bytes.size());
  try {
    // Formats Exiv2 does not know (PGM, say) carry no EXIF it could read.
    if (Exiv2::ImageFactory::getType(data, size) == Exiv2::ImageType::none) return tags;
    // Exiv2 0.27 returns a std::auto_ptr; `auto` keeps the deprecated name out
    // of this file.
    const auto image = Exiv2::ImageFactory::open(data, size);
    image->readMetadata();
    const Exiv2::ExifData& exif = image->exifData();
    if (exif.empty()) return tags;
    tags.make = ExifTagText(exif, "Exif.Image.Make");
    tags.model = ExifTagText(exif, "Exif.Image.Model");
    tags.focal_length_mm = ExifTagNumber(exif, "Exif.Photo.FocalLength");
    tags.focal_length_35mm = ExifTagNumber(exif, "Exif.Photo.FocalLengthIn35mmFilm");
  } catch (const std::exception& e) {
    // Exiv2::AnyError for malformed metadata; also bad_alloc for absurd sizes.
    tags = ExifFocalTags();
    tags.problem = ExifPrintable(e.what());
    if (tags.problem.empty()) tags.problem = "unreadable metadata";
  }
  return tags;
}

std::optional<FocalGuess> ExifFocalGuess(const ExifFocalTags& tags, uint64_t width,
                                         uint64_t height) {
  const double longer_side = static_cast<double>(std::max(width, height));
  const auto plausible = [longer_side](double focal_px) {
    return std::isfinite(focal_px) && focal_px >= 0.1 * longer_side &&
           focal_px <= 20.0 * longer_side;
  };
  if (longer_side <= 0.0) return std::nullopt;
  // The 35 mm equivalent refers to a 36 mm wide frame (COLMAP 3.8 divides by
  // 35, which makes its guesses 3 % longer).
  if (tags.focal_length_35mm > 0.0) {
    const double focal_px = tags.focal_length_35mm / 36.0 * longer_side;
    if (plausible(focal_px)) return FocalGuess{focal_px, FocalSource::kExif35mm};
  }
  if (tags.focal_length_mm > 0.0) {
    if (const auto sensor_width = SensorWidthMm(tags.make, tags.model)) {
      const double focal_px = tags.focal_length_mm / *sensor_width * longer_side;
      if (plausible(focal_px)) return FocalGuess{focal_px, FocalSource::kExifSensorTable};
    }
  }
  return std::nullopt;
}

}  // namespace densesfm
