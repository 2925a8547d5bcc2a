#pragma once
// Sub-pixel refinement of sampled matches at a finer resolution than the dense
// stage (the last step of EpiPM, docs/DESIGN.md "Matching"; done in 2-D so a
// match does not inherit the error of the pair's fundamental matrix). The
// matcher's own grid is coarse (EpiPM's dense stage runs at ~420 px, so one
// cell is 7 px of a 3072 px image); each match is re-fitted by Lucas-Kanade
// with a gain/bias model on a window around it, the window mapped into the
// other image by the warp's local affine map.

#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "densesfm/matching/dense_matcher.h"
#include "densesfm/matching/sampling.h"

namespace densesfm {

// The refinement resolution is the caller's choice (the images it passes;
// matching.subpixel_max_image_size in the pipeline).
struct SubpixelOptions {
  // Window (2r+1)^2 in refinement pixels.
  int window_radius = 5;
  // A refined match may move at most this far from the matcher's, in pixels
  // of the matching resolution (the mutual check's radius); farther means it
  // converged elsewhere and is kept as is.
  double max_shift_px = 3.0;
  int max_iterations = 12;
  // The refined window must correlate at least this well (ZNCC) and no worse
  // than the matcher's position.
  double min_zncc = 0.6;
  // Aperture gate: the smaller eigenvalue of the window's gradient matrix over
  // the larger; below it the shift along the edge is unconstrained.
  double min_eigen_ratio = 0.01;

  void Check() const;
};

// One image at the refinement resolution: smoothed grey and its gradients, and
// the scale from original to refinement pixels.
struct SubpixelImage {
  cv::Mat grey, grad_x, grad_y;  // CV_32F.
  double scale_x = 1.0, scale_y = 1.0;
};

// image: 8-bit grey/BGR already at the refinement resolution; original: the
// size the match coordinates live in.
SubpixelImage MakeSubpixelImage(const cv::Mat& image, cv::Size original);

// Lucas-Kanade alignment of one window: the translation t of
// x_dst = d + L q + t (q the window offsets around s in src, refinement index
// coordinates with pixel centres at integers) with a gain/bias model. Shared
// by the pairwise match refinement and the track refinement's photometric
// polish. Not thread-safe (scratch buffers): one per thread.
class PatchAligner {
 public:
  enum class Outcome { kAligned, kLeftWindow, kAperture, kLowZncc };
  explicit PatchAligner(const SubpixelOptions& options);
  // max_shift: largest |t| in dst refinement px. On kAligned, *aligned = d + t.
  Outcome Align(const SubpixelImage& src, const SubpixelImage& dst, const Eigen::Vector2f& s,
                const Eigen::Vector2f& d, const Eigen::Matrix2f& L, double max_shift,
                Eigen::Vector2f* aligned);

 private:
  SubpixelOptions options_;
  std::vector<float> dx_, dy_;  // Window offsets in src refinement px.
  std::vector<float> tmpl_, value_, gx_, gy_, ox_, oy_;
};

// Least-squares affine map dst ~ A src + b of point correspondences (centred);
// false with fewer than 3 points, a degenerate spread or a folding map.
// rms_residual, when given, receives the fit's RMS residual in dst units.
bool FitLocalAffine(const std::vector<Eigen::Vector2d>& src,
                    const std::vector<Eigen::Vector2d>& dst, Eigen::Matrix2d* affine,
                    double* rms_residual = nullptr);

struct SubpixelStats {
  int refined = 0;      // Moved to the refined position.
  int kept = 0;         // Failed a gate, left where the matcher put it; of these:
  int no_affine = 0;    // off both grids, or too few valid warp neighbours;
  int left_window = 0;  // window left the image or moved beyond max_shift_px;
  int aperture = 0;     // gradients along one direction only;
  int low_zncc = 0;     // correlation below min_zncc or below the start's.
};

// Refines each match's position in the image that is not on its warp grid
// (the grid side stays exact, so tracks still meet on grid points). warp gives
// the local affine map; a and b are the pair's images.
SubpixelStats RefineMatchesSubpixel(const DenseWarp& warp, const SubpixelImage& a,
                                    const SubpixelImage& b, const SubpixelOptions& options,
                                    std::vector<PointMatch>* matches);

}  // namespace densesfm
