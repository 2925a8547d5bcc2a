#pragma once
// A pose checked against the image itself: where a pose rests on few or
// doubtful correspondences (the sparse rescue's lifted SIFT matches, the
// re-registration's dense matches of a pair whose geometry may be wrong), the
// model's points seen from it must look like the image.

#include <limits>

#include <opencv2/core.hpp>

#include "densesfm/scene/reconstruction.h"

namespace densesfm {

// How well the model's points, seen from the pose, match the image: the
// Pearson correlation of the points' grey values with the blurred image at
// their projections, and its contrast, that minus the mean correlation with
// the image shifted by 16 px in eight directions (a chance pose, with no real
// alignment, scores the shifted images as well). Per 4 px cell of the image
// only the nearest point counts, so points hidden behind others do not. NaN
// with fewer than 100 cells.
struct PhotometricScore {
  double correlation = std::numeric_limits<double>::quiet_NaN();
  double contrast = std::numeric_limits<double>::quiet_NaN();
  // Both at least these (NaN fails). Correct poses score a correlation of at
  // least 0.31 and a contrast of 0.08, wrong ones at most 0.22 and 0.02 on
  // the shared scenes (docs/BENCHMARKS.md, "Initial SfM").
  bool Passes(double min_correlation, double min_contrast) const {
    return correlation >= min_correlation && contrast >= min_contrast;
  }
};

// bgr: the image, 8-bit BGR, at `scale` original pixels per pixel (the
// matching resolution).
PhotometricScore ScorePosePhotometrically(const Reconstruction& model, const Camera& camera,
                                          const Rigid3d& cam_from_world, const cv::Mat& bgr,
                                          double scale);

}  // namespace densesfm
