// Built instead of torch_matcher.cc when DENSESFM_WITH_TORCH is OFF.

#include "densesfm/matching/learned_matcher.h"
#include "densesfm/util/error.h"

namespace densesfm {

bool HaveTorchMatcher() { return false; }

std::unique_ptr<DenseMatcher> CreateTorchScriptMatcher(const std::filesystem::path& model_path,
                                                       int /*num_threads*/) {
  ThrowError(
      "{}: this densesfm was built without LibTorch (configure with "
      "-DDENSESFM_WITH_TORCH=ON)",
      model_path.string());
}

}  // namespace densesfm
