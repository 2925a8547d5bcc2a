// NeRF transforms_*.json importer.
#include "densesfm/gt/gt_import.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace densesfm::fuzz;
  const auto path = ScratchDir() / "transforms_train.json";
  WriteBytes(path, AsView(data, size));
  densesfm::GtImportOptions options;
  options.image_width = 64;
  options.image_height = 48;
  ExpectOnlyError([&] { densesfm::ImportNerf(path, options); });
  return 0;
}
