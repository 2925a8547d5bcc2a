#pragma once
// A small synthetic model for the report tests: cameras on a ring looking at a
// coloured sphere above a checkered ground plane, with exact observations.

#include <cstddef>

#include "densesfm/scene/reconstruction.h"

namespace densesfm::testing {

// num_sphere_points on the sphere plus a 12 x 12 ground grid.
Reconstruction MakeReportTestModel(size_t num_images = 8, size_t num_sphere_points = 400);

}  // namespace densesfm::testing
