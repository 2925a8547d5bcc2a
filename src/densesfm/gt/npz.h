#pragma once
// Minimal readers for NumPy archives: a .npz is a zip of .npy files. Enough
// for camera files (IDR/NeuS cameras.npz): stored and deflate zip entries,
// float32/float64/int arrays, little-endian, C order.

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace densesfm {

struct NpyArray {
  std::vector<size_t> shape;
  std::vector<double> data;  // C order, converted to double.
};

// Entry name -> uncompressed bytes. Throws Error naming the file on a
// malformed archive, an unsupported compression method or a CRC mismatch.
std::map<std::string, std::string> ReadZipArchive(const std::filesystem::path& path);

// Parses one .npy file's bytes; `source` names it in errors.
NpyArray ParseNpy(const std::string& bytes, const std::string& source);

// Array name (entry name without ".npy") -> array.
std::map<std::string, NpyArray> ReadNpz(const std::filesystem::path& path);

}  // namespace densesfm
