#include "densesfm/mapping/colmap_process.h"

#include <algorithm>
#include <cstdlib>
#include <deque>
#include <fstream>
#include <regex>

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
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

// The parent's environment with `extra` ("NAME=value") replacing or adding.
std::vector<std::string> ChildEnvironment(const std::vector<std::string>& extra) {
  std::vector<std::string> env;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string entry(*e);
    const std::string name = entry.substr(0, entry.find('='));
    const bool replaced = std::any_of(extra.begin(), extra.end(), [&](const std::string& x) {
      return x.substr(0, x.find('=')) == name;
    });
    if (!replaced) env.push_back(entry);
  }
  env.insert(env.end(), extra.begin(), extra.end());
  return env;
}

std::vector<char*> CStrings(const std::vector<std::string>& strings) {
  std::vector<char*> pointers;
  for (const std::string& s : strings) pointers.push_back(const_cast<char*>(s.c_str()));
  pointers.push_back(nullptr);
  return pointers;
}

// Spawns argv with stdout and stderr on `fd` and stdin on /dev/null. The
// child is killed when this process dies (PR_SET_PDEATHSIG), so a run killed
// mid-stage leaves no COLMAP writing into the work folder that a resumed run
// starts again.
pid_t Spawn(const std::vector<std::string>& argv, int fd, const std::vector<std::string>& env) {
  std::filesystem::path program = argv[0];
  if (argv[0].find('/') == std::string::npos) program = FindOnPath(argv[0]);
  if (program.empty()) return -1;
  std::vector<char*> args = CStrings(argv);
  std::vector<char*> envp = CStrings(env);
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid != 0) return pid;
  // The child: only async-signal-safe calls until exec.
  if (::prctl(PR_SET_PDEATHSIG, SIGKILL) != 0 || ::getppid() != parent) ::_exit(127);
  const int null_fd = ::open("/dev/null", O_RDONLY | O_CLOEXEC);
  if (null_fd < 0 || ::dup2(null_fd, STDIN_FILENO) < 0 || ::dup2(fd, STDOUT_FILENO) < 0 ||
      ::dup2(fd, STDERR_FILENO) < 0) {
    ::_exit(127);
  }
  ::execve(program.c_str(), args.data(), envp.data());
  ::_exit(127);
}

int WaitForExit(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return -1;
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
  return -1;
}

// Runs argv and returns its exit code and everything it printed, through a
// pipe, so that nothing is written to disk.
int CaptureProcess(const std::vector<std::string>& argv, std::string* output) {
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) return -1;
  const pid_t pid = Spawn(argv, fds[1], ChildEnvironment({}));
  ::close(fds[1]);
  if (pid < 0) {
    ::close(fds[0]);
    return -1;
  }
  char buffer[4096];
  for (;;) {
    const ssize_t n = ::read(fds[0], buffer, sizeof(buffer));
    if (n > 0) {
      output->append(buffer, static_cast<size_t>(n));
    } else if (n == 0 || errno != EINTR) {
      break;
    }
  }
  ::close(fds[0]);
  return WaitForExit(pid);
}

}  // namespace

int RunProcess(const std::vector<std::string>& argv, const std::filesystem::path& log_file,
               const std::vector<std::string>& extra_env) {
  if (argv.empty()) return -1;
  const int fd = ::open(log_file.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) ThrowError("{}: cannot open log file", log_file.string());
  const pid_t pid = Spawn(argv, fd, ChildEnvironment(extra_env));
  ::close(fd);
  return pid < 0 ? -1 : WaitForExit(pid);
}

ColmapExecutable FindColmap() {
  ColmapExecutable colmap;
  if (const char* env = std::getenv("DENSESFM_COLMAP"); env != nullptr && *env != '\0') {
    colmap.path = env;
  } else {
    colmap.path = FindOnPath("colmap");
  }
  if (colmap.path.empty()) ThrowError("COLMAP was not found on PATH; {}", kInstallHint);
  std::string text;
  const int rc = CaptureProcess({colmap.path.string(), "help"}, &text);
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
  // glog would otherwise leave a log file per run in /tmp; it goes next to
  // log_file instead (COLMAP's own settings override GLOG_logtostderr).
  const std::filesystem::path glog_dir = log_file.parent_path() / "glog";
  std::filesystem::create_directories(glog_dir);
  const int rc = RunProcess(argv, log_file, {"GLOG_log_dir=" + glog_dir.string()});
  if (rc != 0) {
    ThrowError("colmap {} failed (exit {}); see {}: {}", args.empty() ? "" : args[0], rc,
               log_file.string(), LastLines(log_file, 3));
  }
}

}  // namespace densesfm
