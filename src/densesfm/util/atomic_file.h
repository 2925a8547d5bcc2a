#pragma once
// Outputs are written to a temporary sibling and renamed into place, so a
// killed run or a failed writer never leaves a half-written file behind.

#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

namespace densesfm {

// A temporary sibling is named TARGET + kTemporarySuffix + "HOST.PID.N"; a
// killed writer may leave one, which no reader takes for TARGET.
inline constexpr const char* kTemporarySuffix = ".tmp.";

class AtomicFileWriter {
 public:
  explicit AtomicFileWriter(std::filesystem::path path, bool binary = false);
  ~AtomicFileWriter();  // Removes the temporary file unless Commit() succeeded.
  AtomicFileWriter(const AtomicFileWriter&) = delete;
  AtomicFileWriter& operator=(const AtomicFileWriter&) = delete;

  std::ofstream& stream() { return stream_; }
  // Flushes, checks the stream and renames the temporary file onto the target.
  void Commit();

 private:
  std::filesystem::path path_;
  std::filesystem::path temp_path_;
  std::ofstream stream_;
  bool committed_ = false;
};

// Writes a whole string atomically.
void WriteFileAtomically(const std::filesystem::path& path, const std::string& contents);

// Reads a whole file; throws Error naming the file when it cannot be read.
std::string ReadFileToString(const std::filesystem::path& path);

// Creates the directory (and parents); throws Error naming it on failure.
void CreateDirectories(const std::filesystem::path& path);

// Removes a file or folder tree if it exists; throws Error naming it on failure.
void RemoveAll(const std::filesystem::path& path);

// Copies a file onto `to` through a temporary sibling.
void CopyFileAtomically(const std::filesystem::path& from, const std::filesystem::path& to);

// Renames the finished folder `temp` onto `target`. An old target is moved
// aside first and removed only once the new folder is in place.
void ReplaceFolder(const std::filesystem::path& temp, const std::filesystem::path& target);

// The way every command puts an output folder in place: `write` fills a
// fresh temporary sibling of `target`, which then replaces `target`
// (ReplaceFolder). When `write` throws, the temporary folder is removed and
// `target` is left as it was.
void WriteFolderAtomically(const std::filesystem::path& target,
                           const std::function<void(const std::filesystem::path& temp)>& write);

}  // namespace densesfm
