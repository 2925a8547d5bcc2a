#pragma once
// Photometric polish of tracks: after the kernelized matcher (whose
// training-free features place a keypoint to about a feature-map pixel), each
// query observation of a track is aligned to the track's reference view by
// Lucas-Kanade on image intensities, with the window mapped into the query by
// the local affine map that the neighbouring tracks seen in both views define.
// The reference keypoint stays where it is, so every query of a track aligns
// to one and the same surface patch. Same aligner and gates as the pairwise
// sub-pixel match refinement (matching/subpixel.h).

#include <cstddef>
#include <string>

#include "densesfm/matching/subpixel.h"
#include "densesfm/refinement/track_refinement.h"
#include "densesfm/scene/reconstruction.h"

namespace densesfm {

struct PhotometricPolishOptions {
  // Images are aligned downscaled to this longest side (0: full size), the
  // resolution of the pairwise sub-pixel refinement.
  int max_image_size = 1600;
  // Window, iterations, ZNCC and aperture gates (its max_shift_px, in
  // matching pixels, is the pairwise refinement's; the polish uses the one below).
  SubpixelOptions alignment;
  // Largest move of a query, in pixels of the alignment resolution.
  double max_shift_px = 2.0;
  // The local affine map: nearest observations of other tracks in the
  // reference image (within the radius, alignment px) that are also seen in
  // the query image, at least min_neighbours of them, fitted with an RMS
  // residual below max_affine_residual_px (alignment px; more means the
  // neighbourhood is not one smooth surface, e.g. at an occlusion edge).
  int num_neighbours = 16;
  double neighbour_radius_px = 24.0;
  int min_neighbours = 6;
  double max_affine_residual_px = 1.0;
  int num_threads = -1;  // -1: all cores.

  void Check() const;
};

struct PhotometricPolishStats {
  size_t num_queries = 0;      // Query observations considered.
  size_t num_aligned = 0;      // Moved to the aligned position.
  size_t num_no_affine = 0;    // Too few neighbours or a poor affine fit.
  size_t num_left_window = 0;  // Window left the image or moved too far.
  size_t num_aperture = 0;     // Gradients along one direction only.
  size_t num_low_zncc = 0;     // Correlation too low or worse than the start.
  double mean_shift_px = 0.0;  // Image px, over aligned queries.
  double seconds = 0.0;
  std::string Report() const;  // One line for the log.
};

// Aligns every query observation of every track (>= 2 views) and writes the
// new xy into the model. Throws Error when the loader returns an empty image
// or one whose size differs from the camera's.
PhotometricPolishStats PolishTracks(const PhotometricPolishOptions& options,
                                    const ImageLoader& loader, Reconstruction* reconstruction);

}  // namespace densesfm
