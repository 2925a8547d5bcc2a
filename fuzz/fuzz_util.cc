#include "fuzz_util.h"

#include <unistd.h>

#include <cstdlib>
#include <fstream>
#include <iterator>
#include <system_error>

namespace densesfm::fuzz {

const char* const kCamerasTxt =
    "1 SIMPLE_RADIAL 640 480 500 320 240 0.01\n"
    "2 PINHOLE 800 600 700.5 701.25 400 300\n";
const char* const kImagesTxt =
    "3 1 0 0 0 0 0 0 1 left.png\n"
    "100.5 200.25 10 300 100 -1 320 240 11\n"
    "1 0.9950041652780258 0 0.09983341664682815 0 -0.5 0 0.1 2 right.png\n"
    "110.75 190 10 330.125 245.5 11\n";
const char* const kPoints3DTxt =
    "11 0 0 5 255 128 0 0.5 3 2 1 1\n"
    "10 -1.5 -0.25 4 10 20 30 0.125 3 0 1 0\n";

namespace {
std::filesystem::path g_dir;
void RemoveScratch() {
  std::error_code ec;
  std::filesystem::remove_all(g_dir, ec);
}
}  // namespace

const std::filesystem::path& ScratchDir() {
  if (g_dir.empty()) {
    std::string tmpl = (std::filesystem::temp_directory_path() / "densesfm-fuzz-XXXXXX").string();
    if (mkdtemp(tmpl.data()) == nullptr) std::abort();
    g_dir = tmpl;
    std::atexit(RemoveScratch);
  }
  return g_dir;
}

void WriteBytes(const std::filesystem::path& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) std::abort();  // The harness itself failed, not the reader.
}

std::string ReadBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

}  // namespace densesfm::fuzz
