// Sensor widths of common cameras, for the focal-length prior of photos whose
// EXIF gives FocalLength in millimetres but no 35 mm equivalent (exif_focal.h).
// Widths are the manufacturers' published sensor sizes in millimetres; phones
// are not listed, since they record FocalLengthIn35mmFilm.

#include <array>
#include <cctype>
#include <string>
#include <string_view>

#include "densesfm/pipeline/exif_focal.h"

namespace densesfm {
namespace {

struct SensorEntry {
  const char* make;   // As EXIF Make, compared normalised ("NIKON CORPORATION" holds "nikon").
  const char* model;  // As EXIF Model without the make.
  double width_mm;
};

// One entry per line, so the table reads as a table.
// clang-format off
constexpr std::array kSensorTable = {
    // Canon: full frame and APS-C (22.3 mm).
    SensorEntry{"canon", "EOS 5D", 35.8},
    SensorEntry{"canon", "EOS 5D Mark II", 36.0},
    SensorEntry{"canon", "EOS 5D Mark III", 36.0},
    SensorEntry{"canon", "EOS 5D Mark IV", 36.0},
    SensorEntry{"canon", "EOS 5DS R", 36.0},
    SensorEntry{"canon", "EOS 6D", 35.8},
    SensorEntry{"canon", "EOS 6D Mark II", 35.9},
    SensorEntry{"canon", "EOS-1D X", 36.0},
    SensorEntry{"canon", "EOS R", 36.0},
    SensorEntry{"canon", "EOS R5", 36.0},
    SensorEntry{"canon", "EOS R6", 35.9},
    SensorEntry{"canon", "EOS 7D", 22.3},
    SensorEntry{"canon", "EOS 7D Mark II", 22.4},
    SensorEntry{"canon", "EOS 60D", 22.3},
    SensorEntry{"canon", "EOS 70D", 22.5},
    SensorEntry{"canon", "EOS 80D", 22.3},
    SensorEntry{"canon", "EOS 90D", 22.3},
    SensorEntry{"canon", "EOS 350D DIGITAL", 22.2},
    SensorEntry{"canon", "EOS 400D DIGITAL", 22.2},
    SensorEntry{"canon", "EOS 450D", 22.2},
    SensorEntry{"canon", "EOS 550D", 22.3},
    SensorEntry{"canon", "EOS 600D", 22.3},
    SensorEntry{"canon", "EOS 700D", 22.3},
    SensorEntry{"canon", "EOS 750D", 22.3},
    SensorEntry{"canon", "EOS 800D", 22.3},
    SensorEntry{"canon", "EOS 1100D", 22.2},
    SensorEntry{"canon", "EOS 2000D", 22.3},
    SensorEntry{"canon", "EOS M50", 22.3},
    SensorEntry{"canon", "PowerShot G7 X", 13.2},
    SensorEntry{"canon", "PowerShot G7 X Mark II", 13.2},
    // Nikon: FX and DX (23.5-23.7 mm).
    SensorEntry{"nikon", "D3", 36.0},
    SensorEntry{"nikon", "D4", 36.0},
    SensorEntry{"nikon", "D610", 35.9},
    SensorEntry{"nikon", "D700", 36.0},
    SensorEntry{"nikon", "D750", 35.9},
    SensorEntry{"nikon", "D800", 35.9},
    SensorEntry{"nikon", "D800E", 35.9},
    SensorEntry{"nikon", "D810", 35.9},
    SensorEntry{"nikon", "D850", 35.9},
    SensorEntry{"nikon", "Z 6", 35.9},
    SensorEntry{"nikon", "Z 7", 35.9},
    SensorEntry{"nikon", "D70", 23.7},
    SensorEntry{"nikon", "D80", 23.6},
    SensorEntry{"nikon", "D90", 23.6},
    SensorEntry{"nikon", "D200", 23.6},
    SensorEntry{"nikon", "D300", 23.6},
    SensorEntry{"nikon", "D3200", 23.2},
    SensorEntry{"nikon", "D3300", 23.5},
    SensorEntry{"nikon", "D3400", 23.5},
    SensorEntry{"nikon", "D5300", 23.5},
    SensorEntry{"nikon", "D5600", 23.5},
    SensorEntry{"nikon", "D7000", 23.6},
    SensorEntry{"nikon", "D7100", 23.5},
    SensorEntry{"nikon", "D7200", 23.5},
    SensorEntry{"nikon", "D7500", 23.5},
    // Sony: full frame, APS-C and 1-inch compacts.
    SensorEntry{"sony", "ILCE-7", 35.8},
    SensorEntry{"sony", "ILCE-7M2", 35.8},
    SensorEntry{"sony", "ILCE-7M3", 35.6},
    SensorEntry{"sony", "ILCE-7RM2", 35.9},
    SensorEntry{"sony", "ILCE-7RM3", 35.9},
    SensorEntry{"sony", "ILCE-7RM4", 35.7},
    SensorEntry{"sony", "ILCE-5100", 23.5},
    SensorEntry{"sony", "ILCE-6000", 23.5},
    SensorEntry{"sony", "ILCE-6300", 23.5},
    SensorEntry{"sony", "ILCE-6400", 23.5},
    SensorEntry{"sony", "NEX-5", 23.4},
    SensorEntry{"sony", "NEX-7", 23.5},
    SensorEntry{"sony", "DSC-RX100", 13.2},
    SensorEntry{"sony", "DSC-RX100M3", 13.2},
    // Fujifilm APS-C.
    SensorEntry{"fujifilm", "X-T2", 23.6},
    SensorEntry{"fujifilm", "X-T3", 23.5},
    SensorEntry{"fujifilm", "X-T30", 23.5},
    SensorEntry{"fujifilm", "X-E3", 23.5},
    SensorEntry{"fujifilm", "X100F", 23.6},
    // Micro Four Thirds (17.3 mm).
    SensorEntry{"olympus", "E-M1", 17.3},
    SensorEntry{"olympus", "E-M5", 17.3},
    SensorEntry{"olympus", "E-M10", 17.3},
    SensorEntry{"panasonic", "DMC-GH4", 17.3},
    SensorEntry{"panasonic", "DMC-GX7", 17.3},
    SensorEntry{"panasonic", "DC-GH5", 17.3},
    // Action cameras and drones: 1/2.3-inch (6.17 mm) and 1-inch (13.2 mm).
    SensorEntry{"gopro", "HERO4 Black", 6.17},
    SensorEntry{"gopro", "HERO5 Black", 6.17},
    SensorEntry{"dji", "FC330", 6.17},   // Phantom 4.
    SensorEntry{"dji", "FC220", 6.17},   // Mavic Pro.
    SensorEntry{"dji", "FC6310", 13.2},  // Phantom 4 Pro.
    SensorEntry{"hasselblad", "L1D-20c", 13.2},  // Mavic 2 Pro.
};
// clang-format on

// Lower-case letters and digits only: "ILCE-7M3" and "ilce 7m3" are one model.
std::string SensorTableKey(std::string_view text) {
  std::string key;
  for (const char c : text) {
    const auto u = static_cast<unsigned char>(c);
    if (std::isalnum(u)) key += static_cast<char>(std::tolower(u));
  }
  return key;
}

}  // namespace

std::optional<double> SensorWidthMm(std::string_view make, std::string_view model) {
  const std::string make_key = SensorTableKey(make);
  const std::string model_key = SensorTableKey(model);
  if (make_key.empty() || model_key.empty()) return std::nullopt;
  for (const SensorEntry& entry : kSensorTable) {
    const std::string entry_make = SensorTableKey(entry.make);
    if (make_key.find(entry_make) == std::string::npos) continue;
    // "Canon EOS 5D": the model repeats the make.
    std::string bare_model = model_key;
    if (bare_model.starts_with(entry_make)) bare_model.erase(0, entry_make.size());
    if (bare_model == SensorTableKey(entry.model)) return entry.width_mm;
  }
  return std::nullopt;
}

}  // namespace densesfm
