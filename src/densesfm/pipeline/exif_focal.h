#pragma once
// The focal-length prior of a photo from its EXIF tags, as COLMAP's importer
// derives it: FocalLengthIn35mmFilm scaled to the image, else FocalLength (mm)
// over the sensor width of the camera's make and model from a table, else no
// prior (the caller's default guess). Tags are read with Exiv2 from the bytes
// the image listing already holds.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace densesfm {

// The EXIF tags that determine the focal length; zero where a tag is absent.
struct ExifFocalTags {
  std::string make;                // Exif.Image.Make, trimmed.
  std::string model;               // Exif.Image.Model, trimmed.
  double focal_length_mm = 0.0;    // Exif.Photo.FocalLength.
  double focal_length_35mm = 0.0;  // Exif.Photo.FocalLengthIn35mmFilm.
  // Why the metadata could not be read (corrupt or truncated EXIF); empty
  // when it was read or the file has none.
  std::string problem;
};

// Where a camera's starting focal length comes from.
enum class FocalSource {
  kExif35mm,         // FocalLengthIn35mmFilm / 36 * longer image side.
  kExifSensorTable,  // FocalLength / sensor width (table) * longer image side.
  kDefault,          // CameraSetupOptions::default_focal_factor * longer side.
  kCameraParams,     // --camera-params.
};

// "exif-35mm", "exif-mm+sensor-table", "default", "camera-params".
const char* FocalSourceName(FocalSource source);

struct FocalGuess {
  double focal_px = 0.0;
  FocalSource source = FocalSource::kDefault;
};

// Reads the tags of an image file's bytes (any format Exiv2 knows). Never
// throws: unreadable metadata leaves the values at zero and sets `problem`.
ExifFocalTags ReadExifFocalTags(std::string_view bytes);

// The EXIF focal length in pixels for an image of this decoded size, or none
// when the tags give none (absent, not positive, or implausible: outside 0.1-20
// times the longer side, as a garbled tag would be).
std::optional<FocalGuess> ExifFocalGuess(const ExifFocalTags& tags, uint64_t width,
                                         uint64_t height);

// Sensor width in millimetres of a camera by its EXIF make and model (case,
// blanks and punctuation ignored; the make may repeat in the model, as
// "Canon EOS 5D" does), from a table of common cameras; none if not listed.
std::optional<double> SensorWidthMm(std::string_view make, std::string_view model);

}  // namespace densesfm
