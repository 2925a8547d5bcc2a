#include "densesfm/util/logging.h"

#include <spdlog/sinks/stdout_color_sinks.h>

#include "densesfm/util/error.h"

namespace densesfm {

void SetLogLevel(const std::string& level) {
  const auto parsed = spdlog::level::from_str(level);
  // from_str maps unknown names to "off"; only accept "off" when asked for.
  if (parsed == spdlog::level::off && level != "off") {
    ThrowError("unknown log level '{}' (use trace, debug, info, warn, error or off)", level);
  }
  // Logs go to stderr so that stdout carries only results (tables, JSON).
  static const bool configured = [] {
    auto logger = spdlog::stderr_color_mt("densesfm");
    logger->set_pattern("[%H:%M:%S] %^%l%$ %v");
    spdlog::set_default_logger(logger);
    return true;
  }();
  (void)configured;
  spdlog::set_level(parsed);
}

}  // namespace densesfm
