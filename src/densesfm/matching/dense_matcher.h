#pragma once
// The contract between dense matchers (EpiPM, learned plug-ins) and everything
// downstream (sampling, verification, the match store). Modelled on RoMa's
// symmetric warp, but in ORIGINAL-image pixels with COLMAP's convention (centre
// of the top-left pixel at (0.5, 0.5)).

#include <string>

#include <opencv2/core.hpp>

namespace densesfm {

struct MatchImage {
  std::string name;
  // 8-bit grey or BGR, usually already resized to the matching resolution.
  cv::Mat image;
  // Size of the original image: output coordinates live in this pixel frame.
  // Empty means image.size().
  cv::Size original_size;

  cv::Size OriginalSize() const { return original_size.empty() ? image.size() : original_size; }
};

struct DenseWarp {
  // warp_ab: CV_32FC2 on grid_a (rows = height). Entry (row j, col i) is where
  // the centre of grid cell (i, j) of A lands in B, in B's original pixels.
  // NaN where the matcher has no hypothesis. cert_ab: CV_32F in [0, 1].
  cv::Mat warp_ab, cert_ab;
  cv::Mat warp_ba, cert_ba;  // The same for B -> A on grid_b.
  cv::Size grid_a, grid_b;
  cv::Size original_a, original_b;
  // Original pixels per matching-resolution pixel: converts pixel thresholds
  // (NMS radius, mutual check) given at the matching resolution.
  double match_pixel_a = 1.0, match_pixel_b = 1.0;
  // Empty on success; otherwise "pair failed: reason" and zero certainty.
  std::string failure;

  bool ok() const { return failure.empty(); }
  // Original-pixel position of the centre of grid cell (i, j) of A / B.
  cv::Point2d GridToOriginalA(double i, double j) const {
    return {(i + 0.5) * original_a.width / grid_a.width,
            (j + 0.5) * original_a.height / grid_a.height};
  }
  cv::Point2d GridToOriginalB(double i, double j) const {
    return {(i + 0.5) * original_b.width / grid_b.width,
            (j + 0.5) * original_b.height / grid_b.height};
  }
};

class DenseMatcher {
 public:
  virtual ~DenseMatcher() = default;
  // Never throws for ordinary failures (no texture, no geometry): they are
  // reported in DenseWarp::failure.
  virtual DenseWarp Match(const MatchImage& a, const MatchImage& b) = 0;
  // Certainty above which cells are sampled (EpiPM's certainty is calibrated).
  virtual float SampleThreshold() const { return 0.5f; }
};

}  // namespace densesfm
