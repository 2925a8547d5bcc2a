#pragma once
// COLMAP 3.8 sparse models (cameras, images, points3D) in text and binary.
// Binary round-trips byte for byte: records are written in the order they were
// read (IdMap insertion order) and values are copied bit-exactly.

#include <filesystem>

#include "densesfm/scene/reconstruction.h"

namespace densesfm {

enum class ModelFormat { kText, kBinary };

// Reads DIR/{cameras,images,points3D}.bin, or the .txt files if there are no
// .bin files. Throws Error naming the file (and line for text) on bad input;
// the returned model has passed Reconstruction::Validate().
Reconstruction ReadColmapModel(const std::filesystem::path& dir);
Reconstruction ReadColmapModelText(const std::filesystem::path& dir);
Reconstruction ReadColmapModelBinary(const std::filesystem::path& dir);

// Writes the three files (creating DIR); each file is written atomically.
void WriteColmapModel(const Reconstruction& reconstruction, const std::filesystem::path& dir,
                      ModelFormat format);
void WriteColmapModelText(const Reconstruction& reconstruction, const std::filesystem::path& dir);
void WriteColmapModelBinary(const Reconstruction& reconstruction, const std::filesystem::path& dir);

// True if DIR holds a text or binary model.
bool IsColmapModelDir(const std::filesystem::path& dir);
// Throws Error unless IsColmapModelDir(dir); the message names the missing
// files when some of a model's are there ("has cameras.txt but not
// images.txt, points3D.txt").
void CheckColmapModelDir(const std::filesystem::path& dir);

}  // namespace densesfm
