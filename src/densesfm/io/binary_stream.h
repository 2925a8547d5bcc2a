#pragma once
// Bounds-checked little-endian reading from an in-memory file, and appending
// to a byte buffer. Every read checks the remaining size first, so truncated
// or hostile files give one Error naming the file instead of a crash.

#include <bit>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <string>
#include <type_traits>
#include <utility>

#include "densesfm/util/error.h"

namespace densesfm::io_detail {

static_assert(std::endian::native == std::endian::little,
              "binary COLMAP/PLY files are little-endian; big-endian hosts are unsupported");

// Reads the whole file in one allocation of exactly its size.
std::string ReadBinaryFile(const std::filesystem::path& path);

class BinaryReader {
 public:
  BinaryReader(std::string data, std::filesystem::path path)
      : data_(std::move(data)), path_(std::move(path)) {}

  size_t Remaining() const { return data_.size() - pos_; }
  size_t Position() const { return pos_; }
  const std::filesystem::path& path() const { return path_; }

  template <typename T>
  T Read(const char* what) {
    static_assert(std::is_trivially_copyable_v<T>);
    Require(sizeof(T), what);
    T value;
    std::memcpy(&value, data_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return value;
  }

  // Bytes up to a NUL, which is consumed but not returned.
  std::string ReadCString(const char* what);

  void Skip(size_t bytes, const char* what) {
    Require(bytes, what);
    pos_ += bytes;
  }

  // A record count read from the file must fit in the remaining bytes when
  // every record takes at least `min_record_bytes`; this bounds allocations.
  uint64_t ReadCount(size_t min_record_bytes, const char* what);

  void Require(size_t bytes, const char* what) const {
    if (bytes > Remaining()) {
      ThrowError("{}: truncated at byte {} while reading {} (needs {} more bytes, {} left)",
                 path_.string(), pos_, what, bytes, Remaining());
    }
  }

  // Throws if bytes remain after the last record.
  void ExpectEnd() const;

 private:
  std::string data_;
  std::filesystem::path path_;
  size_t pos_ = 0;
};

class BinaryWriter {
 public:
  template <typename T>
  void Write(T value) {
    static_assert(std::is_trivially_copyable_v<T>);
    char bytes[sizeof(T)];
    std::memcpy(bytes, &value, sizeof(T));
    buffer_.append(bytes, sizeof(T));
  }
  void WriteCString(const std::string& text) {
    buffer_.append(text);
    buffer_.push_back('\0');
  }
  const std::string& buffer() const { return buffer_; }
  std::string& buffer() { return buffer_; }

 private:
  std::string buffer_;
};

}  // namespace densesfm::io_detail
