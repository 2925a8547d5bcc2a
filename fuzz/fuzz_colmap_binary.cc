// COLMAP binary model reader. Byte 0 picks the fuzzed file (cameras, images,
// points3D); the rest is its content, the other two files are the binary form
// of a valid model (written by the project's own writer).
#include "densesfm/io/colmap_model.h"
#include "fuzz_util.h"

namespace {
struct FixedFiles {
  std::string bytes[3];
};

FixedFiles MakeFixedFiles() {
  using namespace densesfm::fuzz;
  const auto text_dir = ScratchDir() / "text";
  const auto bin_dir = ScratchDir() / "bin";
  std::filesystem::create_directories(text_dir);
  WriteBytes(text_dir / "cameras.txt", kCamerasTxt);
  WriteBytes(text_dir / "images.txt", kImagesTxt);
  WriteBytes(text_dir / "points3D.txt", kPoints3DTxt);
  densesfm::WriteColmapModelBinary(densesfm::ReadColmapModelText(text_dir), bin_dir);
  return {{ReadBytes(bin_dir / "cameras.bin"), ReadBytes(bin_dir / "images.bin"),
           ReadBytes(bin_dir / "points3D.bin")}};
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace densesfm::fuzz;
  if (size < 1) return 0;
  static const FixedFiles fixed = MakeFixedFiles();
  const auto dir = ScratchDir() / "model";
  static const bool made = std::filesystem::create_directories(dir);
  (void)made;
  std::string_view files[3] = {fixed.bytes[0], fixed.bytes[1], fixed.bytes[2]};
  files[data[0] % 3] = AsView(data + 1, size - 1);
  WriteBytes(dir / "cameras.bin", files[0]);
  WriteBytes(dir / "images.bin", files[1]);
  WriteBytes(dir / "points3D.bin", files[2]);
  ExpectOnlyError([&] { densesfm::ReadColmapModelBinary(dir); });
  return 0;
}
