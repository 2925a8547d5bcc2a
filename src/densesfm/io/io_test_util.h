#pragma once
// Test-only code for the io tests: a small model that exercises every
// field, exact model comparison, and error-message checks.

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "densesfm/scene/reconstruction.h"

namespace densesfm::io_testing {

// Three cameras of different models, four images (ids inserted out of order),
// points with tracks of length 2-4, and unobserved 2D points.
Reconstruction MakeTestModel();

// Every value equal (quaternions within quat_tolerance per coefficient, to
// allow for COLMAP's normalisation); records compared by id.
void ExpectModelsEqual(const Reconstruction& expected, const Reconstruction& actual,
                       double quat_tolerance = 0.0);

// Runs fn, expects a densesfm::Error whose message contains every part.
void ExpectErrorContains(const std::function<void()>& fn, const std::vector<std::string>& parts);

std::string ReadBytes(const std::filesystem::path& path);
void WriteBytes(const std::filesystem::path& path, const std::string& bytes);

}  // namespace densesfm::io_testing
