#pragma once
// Outputs are written to a temporary sibling and renamed into place, so a
// killed run or a failed writer never leaves a half-written file behind.

#include <filesystem>
#include <fstream>
#include <string>

namespace densesfm {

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

}  // namespace densesfm
