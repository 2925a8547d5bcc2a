// NumPy readers: byte 0 even parses the rest as one .npy, odd writes it as a
// cameras.npz and runs the DTU importer on it (zip + npy + camera decoding).
#include "densesfm/gt/gt_import.h"
#include "densesfm/gt/npz.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace densesfm::fuzz;
  if (size < 1) return 0;
  const std::string rest(AsView(data + 1, size - 1));
  if (data[0] % 2 == 0) {
    ExpectOnlyError([&] { densesfm::ParseNpy(rest, "a.npy"); });
    return 0;
  }
  const auto path = ScratchDir() / "cameras.npz";
  WriteBytes(path, rest);
  densesfm::GtImportOptions options;
  options.image_width = 64;
  options.image_height = 48;
  ExpectOnlyError([&] { densesfm::ImportDtu(path, options); });
  return 0;
}
