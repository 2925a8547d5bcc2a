// `densesfm reconstruct --config FILE`: JSON parsing, overrides and Check().
#include "densesfm/pipeline/pipeline_config.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace densesfm::fuzz;
  const auto path = ScratchDir() / "config.json";
  WriteBytes(path, AsView(data, size));
  ExpectOnlyError([&] {
    densesfm::PipelineConfig config;
    densesfm::ApplyPipelineConfigFile(path, &config);
    config.Check();
    // What --print-config does with the result must not fail either.
    (void)densesfm::PipelineConfigToJson(config).dump();
  });
  return 0;
}
