#include "densesfm/util/logging.h"

#include <memory>

#include <spdlog/sinks/stdout_color_sinks.h>

#include "densesfm/util/error.h"
#include "densesfm/util/progress.h"

namespace densesfm {
namespace {

// The coloured terminal sink, after erasing a progress bar's unfinished line,
// so that log lines do not land in the middle of a bar.
class ProgressAwareSink final : public spdlog::sinks::sink {
 public:
  explicit ProgressAwareSink(std::shared_ptr<spdlog::sinks::sink> inner)
      : inner_(std::move(inner)) {}
  void log(const spdlog::details::log_msg& message) override {
    ProgressBar::ClearTerminalLine();
    inner_->log(message);
  }
  void flush() override { inner_->flush(); }
  void set_pattern(const std::string& pattern) override { inner_->set_pattern(pattern); }
  void set_formatter(std::unique_ptr<spdlog::formatter> formatter) override {
    inner_->set_formatter(std::move(formatter));
  }

 private:
  std::shared_ptr<spdlog::sinks::sink> inner_;
};

}  // namespace

void SetLogLevel(const std::string& level) {
  const auto parsed = spdlog::level::from_str(level);
  // from_str maps unknown names to "off"; only accept "off" when asked for.
  if (parsed == spdlog::level::off && level != "off") {
    ThrowError("unknown log level '{}' (use trace, debug, info, warn, error or off)", level);
  }
  // Logs go to stderr so that stdout carries only results (tables, JSON).
  static const bool configured = [] {
    auto logger = std::make_shared<spdlog::logger>(
        "densesfm", std::make_shared<ProgressAwareSink>(
                        std::make_shared<spdlog::sinks::stderr_color_sink_mt>()));
    logger->set_pattern("[%H:%M:%S] %^%l%$ %v");
    spdlog::set_default_logger(logger);
    return true;
  }();
  (void)configured;
  spdlog::set_level(parsed);
}

}  // namespace densesfm
