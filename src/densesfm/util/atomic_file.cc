#include "densesfm/util/atomic_file.h"

#include <atomic>
#include <sstream>
#include <system_error>

#include <unistd.h>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

std::filesystem::path TempSibling(const std::filesystem::path& path) {
  static std::atomic<unsigned> counter{0};
  std::filesystem::path temp = path;
  temp += fmt::format(".tmp.{}.{}", ::getpid(), counter++);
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

}  // namespace densesfm
