// PLACEHOLDER: replaced by the owner of this command.
#include "densesfm/cli/commands.h"

namespace densesfm::cli {
void RegisterImportGtCommand(CLI::App& app) { (void)app; }
}  // namespace densesfm::cli
