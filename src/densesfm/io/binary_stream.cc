#include "densesfm/io/binary_stream.h"

#include <fstream>
#include <system_error>

namespace densesfm::io_detail {

std::string ReadBinaryFile(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    ThrowError("{}: file does not exist or is not a regular file", path.string());
  }
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) ThrowError("{}: cannot determine size: {}", path.string(), ec.message());
  std::ifstream file(path, std::ios::binary);
  if (!file) ThrowError("{}: cannot open for reading", path.string());
  std::string data(static_cast<size_t>(size), '\0');
  file.read(data.data(), static_cast<std::streamsize>(data.size()));
  if (static_cast<uintmax_t>(file.gcount()) != size) {
    ThrowError("{}: read failed", path.string());
  }
  return data;
}

std::string BinaryReader::ReadCString(const char* what) {
  const size_t end = data_.find('\0', pos_);
  if (end == std::string::npos) {
    ThrowError("{}: truncated at byte {} while reading {} (no terminating NUL)", path_.string(),
               pos_, what);
  }
  std::string text = data_.substr(pos_, end - pos_);
  pos_ = end + 1;
  return text;
}

uint64_t BinaryReader::ReadCount(size_t min_record_bytes, const char* what) {
  const size_t at = pos_;
  const auto count = Read<uint64_t>(what);
  if (min_record_bytes > 0 && count > Remaining() / min_record_bytes) {
    ThrowError("{}: truncated or corrupt: {} {} at byte {} cannot fit in the {} remaining bytes",
               path_.string(), what, count, at, Remaining());
  }
  return count;
}

void BinaryReader::ExpectEnd() const {
  if (Remaining() != 0) {
    ThrowError("{}: {} unexpected trailing bytes after the last record", path_.string(),
               Remaining());
  }
}

}  // namespace densesfm::io_detail
