// Match-store pair files (matching/match_store.h).
#include "densesfm/matching/match_store.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace densesfm::fuzz;
  const auto path = ScratchDir() / "pair.bin";
  WriteBytes(path, AsView(data, size));
  ExpectOnlyError([&] { densesfm::ReadPairMatchesFile(path); });
  return 0;
}
