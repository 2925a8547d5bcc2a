// JPEG structure check of the image listing (truncated files are skipped
// before libjpeg would decode them with grey filler). Besides not crashing:
// a stream it accepts stays accepted with bytes appended after it (camera
// trailers), and loses acceptance when its last byte is cut.
#include <cstdlib>
#include <string>

#include "densesfm/util/jpeg_structure.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view bytes = densesfm::fuzz::AsView(data, size);
  if (densesfm::JpegStructureProblem(bytes)) return 0;
  if (densesfm::JpegStructureProblem(std::string(bytes) + "trailer")) std::abort();
  if (!densesfm::JpegStructureProblem(bytes.substr(0, bytes.size() - 1))) {
    // Cutting the final byte may leave an earlier end-of-image marker (data
    // after it is a trailer); only a stream ending in its first EOI must fail.
    if (bytes.find("\xFF\xD9") + 2 == bytes.size()) std::abort();
  }
  return 0;
}
