#include "densesfm/mapping/colmap_process.h"

#include <cstdlib>
#include <deque>
#include <fstream>
#include <regex>

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include "densesfm/util/error.h"
#include "densesfm/util/string_util.h"

extern char** environ;

namespace densesfm {
namespace {

constexpr const char* kInstallHint =
    "install it with 'apt-get install --no-install-recommends colmap' (or run "
    "scripts/install-deps.sh), or point DENSESFM_COLMAP at the executable";

std::string LastLines(const std::filesystem::path& file, size_t count) {
  std::ifstream in(file);
  std::deque<std::string> lines;
  std::string line;
  while (std::getline(in, line)) {
    if (Trim(line).empty()) continue;
    lines.push_back(line);
    if (lines.size() > count) lines.pop_front();
  }
  std::string joined;
  for (const std::string& l : lines) joined += (joined.empty() ? "" : " | ") + std::string(Trim(l));
  return joined;
}

std::filesystem::path FindOnPath(const std::string& name) {
  const char* path = std::getenv("PATH");
  if (path == nullptr) return {};
  for (const std::string& dir : Split(path, ':')) {
    if (dir.empty()) continue;
    const std::filesystem::path candidate = std::filesystem::path(dir) / name;
    if (::access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return {};
}

}  // namespace

int RunProcess(const std::vector<std::string>& argv, const std::filesystem::path& log_file) {
  if (argv.empty()) return -1;
  const int fd = ::open(log_file.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) ThrowError("{}: cannot open log file", log_file.string());
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, fd, STDOUT_FILENO);
  posix_spawn_file_actions_adddup2(&actions, fd, STDERR_FILENO);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = 0;
  const int rc = ::posix_spawnp(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  ::close(fd);
  if (rc != 0) return -1;
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return -1;
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return -1;
}

ColmapExecutable FindColmap() {
  ColmapExecutable colmap;
  if (const char* env = std::getenv("DENSESFM_COLMAP"); env != nullptr && *env != '\0') {
    colmap.path = env;
  } else {
    colmap.path = FindOnPath("colmap");
  }
  if (colmap.path.empty()) ThrowError("COLMAP was not found on PATH; {}", kInstallHint);
  const std::filesystem::path log =
      std::filesystem::temp_directory_path() / fmt::format("densesfm-colmap-help-{}.log", ::getpid());
  std::filesystem::remove(log);
  const int rc = RunProcess({colmap.path.string(), "help"}, log);
  std::string text;
  {
    std::ifstream in(log);
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  std::filesystem::remove(log);
  if (rc != 0) {
    ThrowError("'{} help' failed (exit {}); {}", colmap.path.string(), rc, kInstallHint);
  }
  std::smatch match;
  if (std::regex_search(text, match, std::regex(R"(COLMAP (\d+\.\d+(\.\d+)?))"))) {
    colmap.version = match[1];
  } else {
    colmap.version = "unknown";
  }
  return colmap;
}

void RunColmap(const ColmapExecutable& colmap, const std::vector<std::string>& args,
               const std::filesystem::path& log_file) {
  std::vector<std::string> argv{colmap.path.string()};
  argv.insert(argv.end(), args.begin(), args.end());
  {
    std::ofstream log(log_file, std::ios::app);
    log << "\n$";
    for (const std::string& a : argv) log << ' ' << a;
    log << '\n';
  }
  const int rc = RunProcess(argv, log_file);
  if (rc != 0) {
    ThrowError("colmap {} failed (exit {}); see {}: {}", args.empty() ? "" : args[0], rc,
               log_file.string(), LastLines(log_file, 3));
  }
}

}  // namespace densesfm
