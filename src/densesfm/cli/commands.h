#pragma once
// Each subcommand lives in its own <name>_command.cc and registers itself on
// the top-level app. Callbacks throw densesfm::Error on bad input; main()
// turns that into a one-line message and exit code 1.

#include <CLI/CLI.hpp>

namespace densesfm::cli {

void RegisterImportGtCommand(CLI::App& app);
void RegisterEvaluateCommand(CLI::App& app);
void RegisterSynthCommand(CLI::App& app);
void RegisterModelConvertCommand(CLI::App& app);
void RegisterMatchCommand(CLI::App& app);
void RegisterPairsCommand(CLI::App& app);
void RegisterExportMatchesCommand(CLI::App& app);
void RegisterMapCommand(CLI::App& app);
void RegisterReconstructCommand(CLI::App& app);
void RegisterRefineCommand(CLI::App& app);
void RegisterExtendCommand(CLI::App& app);

}  // namespace densesfm::cli
