#pragma once
// Structural check of a JPEG file before it is decoded. libjpeg decodes a
// truncated file without an error: it fills the missing part with grey and
// prints "Premature end of JPEG file" without naming the file. Walking the
// marker segments and the entropy-coded data to the end-of-image marker
// finds such files without decoding them.

#include <optional>
#include <string>
#include <string_view>

namespace densesfm {

// Empty when `bytes` is a complete JPEG stream (start marker, segments whose
// lengths fit, entropy-coded scans, end-of-image marker); otherwise the
// problem in a few words, e.g. "truncated: ends inside compressed data".
std::optional<std::string> JpegStructureProblem(std::string_view bytes);

// True for .jpg / .jpeg (any case).
bool HasJpegExtension(std::string_view file_name);

}  // namespace densesfm
