#include "densesfm/matching/match_store.h"

#include <algorithm>
#include <cctype>
#include <cstdint>
#include <cstring>
#include <tuple>

#include <fmt/format.h>

#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

constexpr char kMagic[8] = {'D', 'S', 'F', 'M', 'M', 'T', 'C', 'H'};
constexpr uint32_t kVersion = 1;
constexpr const char* kExtension = ".dsfm-matches";

uint64_t Fnv1a(const char* data, size_t size) {
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i < size; ++i) {
    h ^= static_cast<unsigned char>(data[i]);
    h *= 1099511628211ull;
  }
  return h;
}

template <typename T>
void Put(std::string* out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out->append(bytes, sizeof(T));
}

void PutString(std::string* out, const std::string& s) {
  Put<uint32_t>(out, static_cast<uint32_t>(s.size()));
  out->append(s);
}

class Reader {
 public:
  Reader(const std::filesystem::path& path, const std::string& data) : path_(path), data_(data) {}
  template <typename T>
  T Get(const char* what) {
    Need(sizeof(T), what);
    T value;
    std::memcpy(&value, data_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return value;
  }
  std::string GetString(const char* what) {
    const uint32_t size = Get<uint32_t>(what);
    if (size > 1u << 16)
      ThrowError("{}: corrupt match file ({} length {})", path_.string(), what, size);
    Need(size, what);
    std::string s = data_.substr(pos_, size);
    pos_ += size;
    return s;
  }
  void Need(size_t bytes, const char* what) const {
    if (data_.size() - pos_ < bytes) {
      ThrowError("{}: truncated match file (needed {} more bytes for {}, file has {})",
                 path_.string(), bytes, what, data_.size());
    }
  }
  size_t pos() const { return pos_; }

 private:
  const std::filesystem::path& path_;
  const std::string& data_;
  size_t pos_ = 0;
};

std::string SafeStem(const std::string& name) {
  std::string s;
  for (char c : name)
    s += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '.') ? c : '_';
  if (s.size() > 60) s = s.substr(s.size() - 60);
  return s;
}

}  // namespace

void WritePairMatchesFile(const std::filesystem::path& path, const PairMatches& pair) {
  std::string out(kMagic, sizeof(kMagic));
  Put<uint32_t>(&out, kVersion);
  Put<uint32_t>(&out, pair.ok() ? 0u : 1u);
  PutString(&out, pair.name_a);
  PutString(&out, pair.name_b);
  PutString(&out, pair.failure);
  Put<uint64_t>(&out, pair.matches.size());
  for (const PointMatch& m : pair.matches) {
    for (float v : {m.xa, m.ya, m.xb, m.yb, m.certainty}) Put<float>(&out, v);
  }
  Put<uint64_t>(&out, Fnv1a(out.data(), out.size()));
  WriteFileAtomically(path, out);
}

PairMatches ReadPairMatchesFile(const std::filesystem::path& path) {
  const std::string data = ReadFileToString(path);
  Reader reader(path, data);
  if (data.size() < sizeof(kMagic) || std::memcmp(data.data(), kMagic, sizeof(kMagic)) != 0) {
    ThrowError("{}: not a densesfm match file (bad magic)", path.string());
  }
  reader.Need(sizeof(kMagic), "magic");
  for (size_t i = 0; i < sizeof(kMagic); ++i) reader.Get<char>("magic");
  const uint32_t version = reader.Get<uint32_t>("version");
  if (version != kVersion) {
    ThrowError("{}: unsupported match file version {} (expected {})", path.string(), version,
               kVersion);
  }
  const uint32_t status = reader.Get<uint32_t>("status");
  if (status > 1) ThrowError("{}: corrupt match file (status {})", path.string(), status);
  PairMatches pair;
  pair.name_a = reader.GetString("image name A");
  pair.name_b = reader.GetString("image name B");
  pair.failure = reader.GetString("failure reason");
  if ((status == 1) == pair.failure.empty()) {
    ThrowError("{}: corrupt match file (status and failure reason disagree)", path.string());
  }
  const uint64_t count = reader.Get<uint64_t>("match count");
  if (count > (data.size() - reader.pos()) / (5 * sizeof(float))) {
    ThrowError("{}: truncated match file (header says {} matches, file has {} bytes)",
               path.string(), count, data.size());
  }
  pair.matches.resize(count);
  for (PointMatch& m : pair.matches) {
    m.xa = reader.Get<float>("matches");
    m.ya = reader.Get<float>("matches");
    m.xb = reader.Get<float>("matches");
    m.yb = reader.Get<float>("matches");
    m.certainty = reader.Get<float>("matches");
  }
  const size_t payload = reader.pos();
  const uint64_t checksum = reader.Get<uint64_t>("checksum");
  if (reader.pos() != data.size()) {
    ThrowError("{}: corrupt match file ({} trailing bytes)", path.string(),
               data.size() - reader.pos());
  }
  if (checksum != Fnv1a(data.data(), payload)) {
    ThrowError("{}: corrupt match file (checksum mismatch)", path.string());
  }
  return pair;
}

MatchStore::MatchStore(std::filesystem::path dir) : dir_(std::move(dir)) {
  CreateDirectories(dir_);
}

std::filesystem::path MatchStore::PairPath(const std::string& name_a,
                                           const std::string& name_b) const {
  // Readable stems plus a hash of the exact names, so sanitising never collides.
  const std::string key = name_a + '\n' + name_b;
  return dir_ / fmt::format("{}__{}.{:016x}{}", SafeStem(name_a), SafeStem(name_b),
                            Fnv1a(key.data(), key.size()), kExtension);
}

bool MatchStore::Contains(const std::string& name_a, const std::string& name_b) const {
  std::error_code ec;
  return std::filesystem::is_regular_file(PairPath(name_a, name_b), ec);
}

void MatchStore::Write(const PairMatches& pair) const {
  WritePairMatchesFile(PairPath(pair.name_a, pair.name_b), pair);
}

PairMatches MatchStore::Read(const std::string& name_a, const std::string& name_b) const {
  const auto path = PairPath(name_a, name_b);
  PairMatches pair = ReadPairMatchesFile(path);
  if (pair.name_a != name_a || pair.name_b != name_b) {
    ThrowError("{}: holds pair '{}' '{}', expected '{}' '{}'", path.string(), pair.name_a,
               pair.name_b, name_a, name_b);
  }
  return pair;
}

std::vector<PairMatches> MatchStore::ReadAll() const {
  std::vector<PairMatches> pairs;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir_, ec)) {
    if (!entry.is_regular_file() || entry.path().extension() != kExtension) continue;
    pairs.push_back(ReadPairMatchesFile(entry.path()));
  }
  if (ec) ThrowError("{}: cannot list match directory ({})", dir_.string(), ec.message());
  std::sort(pairs.begin(), pairs.end(), [](const PairMatches& l, const PairMatches& r) {
    return std::tie(l.name_a, l.name_b) < std::tie(r.name_a, r.name_b);
  });
  return pairs;
}

size_t MatchStore::RemoveAbandonedTemporaries(std::chrono::seconds min_age) const {
  const std::string marker = std::string(kExtension) + kTemporarySuffix;
  const auto now = std::filesystem::file_time_type::clock::now();
  size_t removed = 0;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir_, ec)) {
    if (entry.path().filename().string().find(marker) == std::string::npos) continue;
    std::error_code entry_ec;
    const auto written = entry.last_write_time(entry_ec);
    if (entry_ec || now - written < min_age) continue;
    removed += std::filesystem::remove(entry.path(), entry_ec) ? 1 : 0;
  }
  if (ec) ThrowError("{}: cannot list match directory ({})", dir_.string(), ec.message());
  return removed;
}

void ExportMatchesText(const MatchStore& store, const std::filesystem::path& output) {
  AtomicFileWriter writer(output);
  auto& out = writer.stream();
  for (const PairMatches& pair : store.ReadAll()) {
    out << fmt::format("{} {} {}\n", pair.name_a, pair.name_b, pair.matches.size());
    for (const PointMatch& m : pair.matches) {
      out << fmt::format("{} {} {} {} {}\n", m.xa, m.ya, m.xb, m.yb, m.certainty);
    }
  }
  writer.Commit();
}

}  // namespace densesfm
