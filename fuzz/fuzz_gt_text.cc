// Text ground-truth formats. Byte 0 picks the importer: Strecha .camera,
// Middlebury _par.txt, projmatrix; the rest is the one camera file. The image
// size comes from the options, so no image files are needed.
#include "densesfm/gt/gt_import.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace densesfm::fuzz;
  if (size < 1) return 0;
  const auto dir = ScratchDir() / "gt";
  static const bool made = std::filesystem::create_directories(dir);
  (void)made;
  densesfm::GtImportOptions options;
  options.image_width = 640;
  options.image_height = 480;
  const std::string_view content = AsView(data + 1, size - 1);
  switch (data[0] % 3) {
    case 0:
      WriteBytes(dir / "0000.jpg.camera", content);
      ExpectOnlyError([&] { densesfm::ImportStrecha(dir / "0000.jpg.camera", options); });
      ExpectOnlyError([&] { densesfm::ImportStrecha(dir, options); });
      std::filesystem::remove(dir / "0000.jpg.camera");
      break;
    case 1:
      WriteBytes(dir / "x_par.txt", content);
      ExpectOnlyError([&] { densesfm::ImportMiddlebury(dir / "x_par.txt", options); });
      break;
    default:
      WriteBytes(dir / "000.projmatrix", content);
      ExpectOnlyError([&] { densesfm::ImportProjMatrix(dir, options); });
      std::filesystem::remove(dir / "000.projmatrix");
      break;
  }
  return 0;
}
