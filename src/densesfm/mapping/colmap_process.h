#pragma once
// COLMAP 3.8 is a real dependency started as a process (CLI only; Debian ships
// no library). Everything it prints goes to a log file; failures surface as
// densesfm::Error with the log's last lines.

#include <filesystem>
#include <string>
#include <vector>

namespace densesfm {

struct ColmapExecutable {
  std::filesystem::path path;
  std::string version;  // e.g. "3.8"
};

// Finds `colmap` ($DENSESFM_COLMAP, else PATH), runs `colmap help` and parses
// the version. Throws Error with install instructions when it is missing or
// does not start.
ColmapExecutable FindColmap();

// Runs `colmap <args...>` with output appended to log_file and glog's files
// in log_file's folder / "glog". Throws Error with the command, exit status
// and the last log lines on failure.
void RunColmap(const ColmapExecutable& colmap, const std::vector<std::string>& args,
               const std::filesystem::path& log_file);

// Runs a program, appending stdout+stderr to log_file; returns the exit code
// (128 + signal when killed, -1 when it could not be started). extra_env
// entries ("NAME=value") are added to or replace the inherited environment.
int RunProcess(const std::vector<std::string>& argv, const std::filesystem::path& log_file,
               const std::vector<std::string>& extra_env = {});

}  // namespace densesfm
