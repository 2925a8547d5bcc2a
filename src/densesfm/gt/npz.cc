#include "densesfm/gt/npz.h"

#include <bit>
#include <cmath>
#include <cstring>
#include <limits>

#include <zlib.h>

#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "densesfm/util/string_util.h"

namespace densesfm {
namespace {

static_assert(std::endian::native == std::endian::little,
              "the zip/npy readers assume a little-endian host");

uint64_t ReadLE(const std::string& bytes, size_t offset, int num_bytes) {
  uint64_t value = 0;
  for (int i = num_bytes - 1; i >= 0; --i) {
    value = (value << 8) | static_cast<unsigned char>(bytes[offset + static_cast<size_t>(i)]);
  }
  return value;
}

constexpr uint32_t kEndOfCentralDirSignature = 0x06054b50;
constexpr uint32_t kCentralDirSignature = 0x02014b50;
constexpr uint32_t kLocalHeaderSignature = 0x04034b50;
constexpr uint64_t kZip64Marker = 0xFFFFFFFFu;

std::string Inflate(const std::string& compressed, uint64_t size, const std::string& source) {
  std::string out(size, '\0');
  z_stream stream{};
  // Negative window bits: raw deflate data, as zip stores it (no zlib header).
  if (inflateInit2(&stream, -MAX_WBITS) != Z_OK) ThrowError("{}: zlib init failed", source);
  stream.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(compressed.data()));
  stream.avail_in = static_cast<uInt>(compressed.size());
  stream.next_out = reinterpret_cast<Bytef*>(out.data());
  stream.avail_out = static_cast<uInt>(out.size());
  const int result = inflate(&stream, Z_FINISH);
  const uint64_t produced = stream.total_out;
  inflateEnd(&stream);
  if (result != Z_STREAM_END || produced != size) {
    ThrowError("{}: corrupt deflate data", source);
  }
  return out;
}

}  // namespace

std::map<std::string, std::string> ReadZipArchive(const std::filesystem::path& path) {
  const std::string file = path.string();
  const std::string bytes = ReadFileToString(path);
  // The end-of-central-directory record is within the last 22 + 65535 bytes.
  if (bytes.size() < 22) ThrowError("{}: not a zip archive (too short)", file);
  size_t eocd = std::string::npos;
  const size_t lowest = bytes.size() > 22 + 65535 ? bytes.size() - 22 - 65535 : 0;
  for (size_t pos = bytes.size() - 22 + 1; pos-- > lowest;) {
    if (ReadLE(bytes, pos, 4) == kEndOfCentralDirSignature) {
      eocd = pos;
      break;
    }
  }
  if (eocd == std::string::npos) ThrowError("{}: not a zip archive (no end record)", file);
  const uint64_t num_entries = ReadLE(bytes, eocd + 10, 2);
  uint64_t cd_offset = ReadLE(bytes, eocd + 16, 4);
  if (cd_offset == kZip64Marker || num_entries == 0xFFFF) {
    ThrowError("{}: zip64 archives (> 4 GB or > 65535 entries) are not supported", file);
  }

  std::map<std::string, std::string> entries;
  size_t pos = cd_offset;
  for (uint64_t i = 0; i < num_entries; ++i) {
    if (pos + 46 > bytes.size() || ReadLE(bytes, pos, 4) != kCentralDirSignature) {
      ThrowError("{}: corrupt zip central directory (entry {})", file, i + 1);
    }
    const uint64_t method = ReadLE(bytes, pos + 10, 2);
    const uint32_t crc = static_cast<uint32_t>(ReadLE(bytes, pos + 16, 4));
    uint64_t compressed_size = ReadLE(bytes, pos + 20, 4);
    uint64_t size = ReadLE(bytes, pos + 24, 4);
    const size_t name_length = ReadLE(bytes, pos + 28, 2);
    const size_t extra_length = ReadLE(bytes, pos + 30, 2);
    const size_t comment_length = ReadLE(bytes, pos + 32, 2);
    uint64_t local_offset = ReadLE(bytes, pos + 42, 4);
    if (pos + 46 + name_length + extra_length > bytes.size()) {
      ThrowError("{}: corrupt zip central directory (entry {})", file, i + 1);
    }
    const std::string name = bytes.substr(pos + 46, name_length);
    // Zip64 extra field (id 1): 8-byte values for the fields marked 0xFFFFFFFF,
    // in the order size, compressed size, offset (numpy writes these).
    for (size_t e = pos + 46 + name_length; e + 4 <= pos + 46 + name_length + extra_length;) {
      const uint64_t id = ReadLE(bytes, e, 2);
      const size_t length = ReadLE(bytes, e + 2, 2);
      size_t v = e + 4;
      const size_t end = v + length;
      if (end > bytes.size()) ThrowError("{}: corrupt zip extra field in '{}'", file, name);
      if (id == 1) {
        for (uint64_t* field : {&size, &compressed_size, &local_offset}) {
          if (*field == kZip64Marker && v + 8 <= end) {
            *field = ReadLE(bytes, v, 8);
            v += 8;
          }
        }
      }
      e = end;
    }
    pos += 46 + name_length + extra_length + comment_length;

    // Written so that a zip64 offset near 2^64 cannot wrap around the check.
    if (local_offset > bytes.size() || bytes.size() - local_offset < 30 ||
        ReadLE(bytes, local_offset, 4) != kLocalHeaderSignature) {
      ThrowError("{}: corrupt zip local header for '{}'", file, name);
    }
    const size_t data_offset = local_offset + 30 + ReadLE(bytes, local_offset + 26, 2) +
                               ReadLE(bytes, local_offset + 28, 2);
    if (data_offset > bytes.size() || compressed_size > bytes.size() - data_offset) {
      ThrowError("{}: zip entry '{}' is truncated", file, name);
    }
    std::string data = bytes.substr(data_offset, compressed_size);
    const std::string source = file + ":" + name;
    if (method == 8) {
      // Deflate expands at most ~1032:1; a larger declared size would make
      // Inflate allocate (and zero) up to 2^64 bytes before failing.
      if (size > (compressed_size + 1) * 1032) {
        ThrowError("{}: declared size {} impossible for {} deflated bytes", source, size,
                   compressed_size);
      }
      data = Inflate(data, size, source);
    } else if (method != 0) {
      ThrowError("{}: unsupported zip compression method {} (only stored and deflate)", source,
                 method);
    } else if (size != compressed_size) {
      ThrowError("{}: stored zip entry with mismatching sizes", source);
    }
    const uint32_t actual_crc = static_cast<uint32_t>(
        crc32(0L, reinterpret_cast<const Bytef*>(data.data()), static_cast<uInt>(data.size())));
    if (actual_crc != crc) ThrowError("{}: CRC mismatch (corrupt archive)", source);
    entries[name] = std::move(data);
  }
  return entries;
}

NpyArray ParseNpy(const std::string& bytes, const std::string& source) {
  if (bytes.size() < 10 || bytes.compare(0, 6, "\x93NUMPY") != 0) {
    ThrowError("{}: not a .npy array (bad magic)", source);
  }
  const int major = static_cast<unsigned char>(bytes[6]);
  size_t header_length = 0, header_start = 0;
  if (major == 1) {
    header_length = ReadLE(bytes, 8, 2);
    header_start = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) ThrowError("{}: truncated .npy header", source);
    header_length = ReadLE(bytes, 8, 4);
    header_start = 12;
  } else {
    ThrowError("{}: unsupported .npy version {}", source, major);
  }
  if (header_start + header_length > bytes.size()) ThrowError("{}: truncated .npy header", source);
  const std::string header = bytes.substr(header_start, header_length);

  // The header is a Python dict literal: {'descr': '<f8', 'fortran_order':
  // False, 'shape': (4, 4), }. Pull out the three keys by position.
  auto value_after = [&](const std::string& key) -> size_t {
    const size_t k = header.find("'" + key + "'");
    if (k == std::string::npos) ThrowError("{}: .npy header lacks '{}'", source, key);
    const size_t colon = header.find(':', k);
    if (colon == std::string::npos) ThrowError("{}: malformed .npy header", source);
    return header.find_first_not_of(' ', colon + 1);
  };
  size_t d = value_after("descr");
  if (d == std::string::npos || header[d] != '\'') ThrowError("{}: malformed .npy descr", source);
  const size_t d_end = header.find('\'', d + 1);
  if (d_end == std::string::npos) ThrowError("{}: malformed .npy descr", source);
  const std::string descr = header.substr(d + 1, d_end - d - 1);
  const size_t f = value_after("fortran_order");
  // value_after() is npos when only blanks follow the colon (found by fuzz_gt_npz).
  if (f == std::string::npos) ThrowError("{}: malformed .npy header", source);
  if (header.compare(f, 4, "True") == 0) {
    ThrowError("{}: Fortran-order arrays are not supported", source);
  }
  const size_t s = value_after("shape");
  const size_t s_end = header.find(')', s);
  if (s == std::string::npos || header[s] != '(' || s_end == std::string::npos) {
    ThrowError("{}: malformed .npy shape", source);
  }
  NpyArray array;
  // The element count must not wrap: a wrapped count passes the size check
  // below and then disagrees with the shape (or asks for an impossible vector).
  constexpr size_t kMaxSize = std::numeric_limits<size_t>::max();
  size_t count = 1;
  bool has_zero = false, too_large = false;
  for (const std::string& token : Split(header.substr(s + 1, s_end - s - 1), ',')) {
    const std::string_view trimmed = Trim(token);
    if (trimmed.empty()) continue;
    const auto dim = ParseUnsigned(trimmed);
    if (!dim) ThrowError("{}: malformed .npy shape", source);
    array.shape.push_back(*dim);
    if (*dim == 0) {
      has_zero = true;
    } else if (count > kMaxSize / *dim) {
      too_large = true;
    } else {
      count *= *dim;
    }
  }
  if (has_zero) count = 0;
  if (too_large && !has_zero) ThrowError("{}: .npy shape too large", source);

  size_t item_size = 0;
  if (descr == "<f8" || descr == "<i8") {
    item_size = 8;
  } else if (descr == "<f4" || descr == "<i4") {
    item_size = 4;
  } else {
    ThrowError("{}: unsupported .npy dtype '{}' (float32/float64/int32/int64, little-endian)",
               source, descr);
  }
  const size_t data_start = header_start + header_length;
  if (count > kMaxSize / item_size) ThrowError("{}: .npy shape too large", source);
  if (bytes.size() - data_start < count * item_size) {
    ThrowError("{}: .npy data truncated ({} values expected)", source, count);
  }
  array.data.resize(count);
  const char* p = bytes.data() + data_start;
  for (size_t i = 0; i < count; ++i, p += item_size) {
    if (descr == "<f8") {
      std::memcpy(&array.data[i], p, 8);
    } else if (descr == "<f4") {
      float v;
      std::memcpy(&v, p, 4);
      array.data[i] = v;
    } else if (descr == "<i8") {
      int64_t v;
      std::memcpy(&v, p, 8);
      array.data[i] = static_cast<double>(v);
    } else {
      int32_t v;
      std::memcpy(&v, p, 4);
      array.data[i] = v;
    }
  }
  return array;
}

std::map<std::string, NpyArray> ReadNpz(const std::filesystem::path& path) {
  std::map<std::string, NpyArray> arrays;
  for (const auto& [name, bytes] : ReadZipArchive(path)) {
    std::string key = name;
    if (EndsWith(key, ".npy")) key.resize(key.size() - 4);
    arrays[key] = ParseNpy(bytes, path.string() + ":" + name);
  }
  return arrays;
}

}  // namespace densesfm
