#include "densesfm/util/progress.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <unistd.h>

namespace densesfm {
namespace {

// The stream of the terminal bar whose line is drawn without a newline, if any.
std::atomic<std::FILE*> open_terminal_line{nullptr};

// Rates over the first instants are noise (a first batch of work done in
// microseconds shows as millions per second).
constexpr double kMinSecondsForRate = 0.5;

}  // namespace

void ProgressBar::ClearTerminalLine() {
  if (std::FILE* out = open_terminal_line.exchange(nullptr)) {
    std::fputs("\r\x1b[K", out);
    std::fflush(out);
  }
}

ProgressBar::ProgressBar(std::string label, size_t total, std::FILE* out)
    : label_(std::move(label)), total_(total), out_(out),
      is_terminal_(::isatty(::fileno(out)) != 0), start_(std::chrono::steady_clock::now()),
      last_print_(start_) {}

ProgressBar::~ProgressBar() { Finish(); }

void ProgressBar::Tick(size_t count) {
  done_ += count;
  const auto now = std::chrono::steady_clock::now();
  std::unique_lock lock(mutex_, std::try_to_lock);
  if (!lock.owns_lock() || finished_) return;
  const double since_print = std::chrono::duration<double>(now - last_print_).count();
  const size_t decile = total_ > 0 ? done_.load() * 10 / total_ : 0;
  const bool due =
      is_terminal_ ? since_print >= 0.1 : (decile > last_printed_decile_ || since_print >= 5.0);
  if (due) {
    last_printed_decile_ = decile;
    last_print_ = now;
    Print(false);
  }
}

void ProgressBar::SetStatus(std::string status) {
  std::lock_guard lock(mutex_);
  status_ = std::move(status);
}

void ProgressBar::Finish() {
  std::lock_guard lock(mutex_);
  if (finished_) return;
  finished_ = true;
  Print(true);
}

std::string ProgressBar::FormatDuration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "?";
  if (seconds < 60) return fmt::format("{:.1f}s", seconds);
  const auto total = static_cast<long long>(std::llround(seconds));
  if (total < 3600) return fmt::format("{}m{:02}s", total / 60, total % 60);
  return fmt::format("{}h{:02}m", total / 3600, (total % 3600) / 60);
}

void ProgressBar::Print(bool final_line) {
  const size_t done = std::min(done_.load(), total_ > 0 ? total_ : done_.load());
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const bool rate_known = final_line || elapsed >= kMinSecondsForRate;
  const double rate = rate_known && elapsed > 0 ? static_cast<double>(done) / elapsed : 0.0;
  const double eta = rate > 0 ? static_cast<double>(total_ - done) / rate : -1.0;
  const std::string rate_text = rate_known ? fmt::format("{:.1f}/s", rate) : std::string("-/s");
  std::string line;
  if (is_terminal_) {
    constexpr int kWidth = 24;
    const int filled = total_ > 0 ? static_cast<int>(kWidth * done / total_) : kWidth;
    line = fmt::format("\r{} [{}{}] {}/{} {} ", label_, std::string(filled, '#'),
                       std::string(kWidth - filled, '.'), done, total_, rate_text);
  } else {
    line = fmt::format("{}: {}/{} {} ", label_, done, total_, rate_text);
  }
  line += final_line ? fmt::format("done in {}", FormatDuration(elapsed))
                     : fmt::format("ETA {}", FormatDuration(eta));
  if (!status_.empty()) line += " | " + status_;
  if (is_terminal_) line += "\x1b[K";  // Clear the rest of a longer previous line.
  if (final_line || !is_terminal_) line += '\n';
  std::fputs(line.c_str(), out_);
  std::fflush(out_);
  if (is_terminal_) open_terminal_line = final_line ? nullptr : out_;
}

}  // namespace densesfm
