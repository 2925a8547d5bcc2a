// densesfm command-line entry point: a thin layer over the stage libraries.

#include <csignal>
#include <cstdio>
#include <exception>
#include <string>

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <opencv2/core/utils/logger.hpp>

#include "densesfm/cli/commands.h"
#include "densesfm/util/error.h"
#include "densesfm/util/logging.h"
#include "densesfm/version.h"

namespace {

// Ctrl-C: say what survives, then die of the signal as usual (exit status
// 130). Every stage writes its result atomically, so nothing half-written
// is left, and `reconstruct --resume` continues from the last finished stage.
extern "C" void OnInterrupt(int signal_number) {
  static const char kMessage[] =
      "\ndensesfm: interrupted; finished stages are kept (run the same reconstruct command "
      "with --resume to continue)\n";
  if (::write(STDERR_FILENO, kMessage, sizeof(kMessage) - 1) < 0) {
    // Nothing else can be done from a signal handler.
  }
  std::signal(signal_number, SIG_DFL);
  std::raise(signal_number);
}

}  // namespace

int main(int argc, char** argv) {
  // A shell starts background jobs with SIGINT ignored; that stays so.
  if (std::signal(SIGINT, OnInterrupt) == SIG_IGN) std::signal(SIGINT, SIG_IGN);
  // Our own messages name the file and the problem; OpenCV's decoder warnings
  // would add a second, differently formatted line for the same failure.
  cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_ERROR);
  CLI::App app{"densesfm: dense Structure-from-Motion (Dense-SfM, CVPR 2025) on the CPU"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("densesfm ") + densesfm::kVersion);
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error or off")
      ->capture_default_str();
  app.parse_complete_callback([&] { densesfm::SetLogLevel(log_level); });

  densesfm::cli::RegisterImportGtCommand(app);
  densesfm::cli::RegisterEvaluateCommand(app);
  densesfm::cli::RegisterSynthCommand(app);
  densesfm::cli::RegisterModelConvertCommand(app);
  densesfm::cli::RegisterPairsCommand(app);
  densesfm::cli::RegisterMatchCommand(app);
  densesfm::cli::RegisterExportMatchesCommand(app);
  densesfm::cli::RegisterMapCommand(app);
  densesfm::cli::RegisterReconstructCommand(app);
  densesfm::cli::RegisterRefineCommand(app);
  densesfm::cli::RegisterExtendCommand(app);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version are "errors" with exit code 0 that print the text.
    if (e.get_exit_code() == 0) return app.exit(e);
    // Usage errors follow the rule of every other error: one line, exit 1.
    std::fprintf(stderr, "densesfm: error: %s (see --help)\n", e.what());
    return 1;
  } catch (const densesfm::Error& e) {
    std::fprintf(stderr, "densesfm: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "densesfm: internal error: %s\n", e.what());
    return 3;
  }
  return 0;
}
