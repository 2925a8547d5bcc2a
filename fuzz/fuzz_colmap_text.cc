// COLMAP text model reader. Byte 0 picks the fuzzed file (cameras, images,
// points3D); the rest is its content, the other two files are a valid model.
#include "densesfm/io/colmap_model.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace densesfm::fuzz;
  if (size < 1) return 0;
  const auto dir = ScratchDir() / "model";
  static const bool made = std::filesystem::create_directories(dir);
  (void)made;
  std::string_view files[3] = {kCamerasTxt, kImagesTxt, kPoints3DTxt};
  files[data[0] % 3] = AsView(data + 1, size - 1);
  WriteBytes(dir / "cameras.txt", files[0]);
  WriteBytes(dir / "images.txt", files[1]);
  WriteBytes(dir / "points3D.txt", files[2]);
  ExpectOnlyError([&] { densesfm::ReadColmapModelText(dir); });
  return 0;
}
