#pragma once
// A thread-safe progress bar for long loops. On a terminal it redraws one line
// (count, rate, ETA, status) at most ten times a second; otherwise it prints a
// plain line every ten percent or five seconds, so logs stay readable.

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdio>
#include <mutex>
#include <string>

namespace densesfm {

class ProgressBar {
 public:
  ProgressBar(std::string label, size_t total, std::FILE* out = stderr);
  ~ProgressBar();  // Finishes the bar if the caller did not.
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;

  void Tick(size_t count = 1);
  // Free text shown after the counters, e.g. "loss 0.041, 81k Gaussians".
  void SetStatus(std::string status);
  void Finish();

  size_t done() const { return done_.load(); }
  // Formats seconds as "1h02m", "3m05s" or "12.3s".
  static std::string FormatDuration(double seconds);
  // Erases a bar's unfinished line on the terminal, if one is shown, so that
  // a log line printed now starts at the left margin (the bar redraws on its
  // next tick). The console log sink calls it before every line.
  static void ClearTerminalLine();

 private:
  void Print(bool final_line);

  std::string label_;
  size_t total_;
  std::FILE* out_;
  bool is_terminal_;
  std::atomic<size_t> done_{0};
  std::mutex mutex_;
  std::string status_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_print_;
  size_t last_printed_decile_ = 0;
  bool finished_ = false;
};

}  // namespace densesfm
