// PLY reader (ASCII and binary little-endian): point clouds and meshes.
#include "densesfm/io/ply.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace densesfm::fuzz;
  const auto path = ScratchDir() / "cloud.ply";
  WriteBytes(path, AsView(data, size));
  ExpectOnlyError([&] { densesfm::ReadPly(path); });
  ExpectOnlyError([&] { densesfm::ReadPlyMesh(path); });
  return 0;
}
