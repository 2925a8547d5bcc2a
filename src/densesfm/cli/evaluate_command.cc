// PLACEHOLDER: replaced by the owner of this command.
#include "densesfm/cli/commands.h"

namespace densesfm::cli {
void RegisterEvaluateCommand(CLI::App& app) { (void)app; }
}  // namespace densesfm::cli
