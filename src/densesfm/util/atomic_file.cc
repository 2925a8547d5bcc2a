#include "densesfm/util/atomic_file.h"

#include <atomic>
#include <sstream>
#include <system_error>

#include <unistd.h>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

// Host, process and a counter: unique among the processes of every machine
// that writes into one shared folder (the tasks of a cluster job).
std::filesystem::path TempSibling(const std::filesystem::path& path) {
  static std::atomic<unsigned> counter{0};
  static const std::string host = [] {
    char name[256] = {};
    if (::gethostname(name, sizeof(name) - 1) != 0) return std::string("host");
    std::string safe;
    for (const char* c = name; *c != '\0'; ++c) safe += (*c == '/' || *c == '.') ? '_' : *c;
    return safe;
  }();
  std::filesystem::path temp = path;
  temp += fmt::format("{}{}.{}.{}", kTemporarySuffix, host, ::getpid(), counter++);
  return temp;
}

}  // namespace

AtomicFileWriter::AtomicFileWriter(std::filesystem::path path, bool binary)
    : path_(std::move(path)), temp_path_(TempSibling(path_)) {
  stream_.open(temp_path_, binary ? std::ios::binary | std::ios::out : std::ios::out);
  if (!stream_) ThrowError("{}: cannot open for writing", path_.string());
}

AtomicFileWriter::~AtomicFileWriter() {
  if (!committed_) {
    stream_.close();
    std::error_code ec;
    std::filesystem::remove(temp_path_, ec);
  }
}

void AtomicFileWriter::Commit() {
  stream_.flush();
  if (!stream_) ThrowError("{}: write failed (disk full?)", path_.string());
  stream_.close();
  std::error_code ec;
  std::filesystem::rename(temp_path_, path_, ec);
  if (ec) ThrowError("{}: cannot move into place: {}", path_.string(), ec.message());
  committed_ = true;
}

void WriteFileAtomically(const std::filesystem::path& path, const std::string& contents) {
  AtomicFileWriter writer(path, /*binary=*/true);
  writer.stream().write(contents.data(), static_cast<std::streamsize>(contents.size()));
  writer.Commit();
}

std::string ReadFileToString(const std::filesystem::path& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) ThrowError("{}: cannot open for reading", path.string());
  std::ostringstream buffer;
  buffer << file.rdbuf();
  if (file.bad()) ThrowError("{}: read failed", path.string());
  return buffer.str();
}

void CreateDirectories(const std::filesystem::path& path) {
  std::error_code ec;
  std::filesystem::create_directories(path, ec);
  if (ec) ThrowError("{}: cannot create directory: {}", path.string(), ec.message());
}

void RemoveAll(const std::filesystem::path& path) {
  std::error_code ec;
  std::filesystem::remove_all(path, ec);
  if (ec) ThrowError("{}: cannot remove: {}", path.string(), ec.message());
}

void CopyFileAtomically(const std::filesystem::path& from, const std::filesystem::path& to) {
  const std::filesystem::path temp = TempSibling(to);
  std::error_code ec;
  std::filesystem::copy_file(from, temp, std::filesystem::copy_options::overwrite_existing, ec);
  if (ec) {
    std::filesystem::remove(temp, ec);
    ThrowError("{}: cannot copy to {}: {}", from.string(), to.string(), ec.message());
  }
  std::filesystem::rename(temp, to, ec);
  if (ec) ThrowError("{}: cannot move into place: {}", to.string(), ec.message());
}

void ReplaceFolder(const std::filesystem::path& temp, const std::filesystem::path& target) {
  std::error_code ec;
  std::filesystem::path old;
  if (std::filesystem::exists(target, ec)) {
    old = target;
    old += fmt::format(".old.{}", ::getpid());
    RemoveAll(old);
    std::filesystem::rename(target, old, ec);
    if (ec) ThrowError("{}: cannot replace the existing output: {}", target.string(), ec.message());
  }
  std::filesystem::rename(temp, target, ec);
  if (ec) {
    const std::string reason = ec.message();
    if (!old.empty()) std::filesystem::rename(old, target, ec);  // Put the old one back.
    ThrowError("{}: cannot move into place: {}", target.string(), reason);
  }
  if (!old.empty()) std::filesystem::remove_all(old, ec);
}

void WriteFolderAtomically(const std::filesystem::path& target,
                           const std::function<void(const std::filesystem::path& temp)>& write) {
  const std::filesystem::path temp = TempSibling(target);
  RemoveAll(temp);
  CreateDirectories(temp);
  try {
    write(temp);
    ReplaceFolder(temp, target);
  } catch (...) {
    std::error_code ec;
    std::filesystem::remove_all(temp, ec);
    throw;
  }
}

}  // namespace densesfm
