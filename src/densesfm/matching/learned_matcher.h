#pragma once
// Learned dense matchers (RoMa/DKM-style TorchScript modules, paper §3.1;
// docs/DESIGN.md, "Matching"). The network only predicts; the RoMa post-processing into DenseWarp
// (attenuation, sigmoid, out-of-range rejection, pixel conversion) lives here,
// free of LibTorch so it is tested in every build. The LibTorch part is in
// torch_matcher.cc (DENSESFM_WITH_TORCH) behind CreateTorchScriptMatcher.

#include <array>
#include <filesystem>
#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include "densesfm/matching/dense_matcher.h"

namespace densesfm {

// The JSON sidecar MODEL.pt.json; every key is optional except width/height.
struct LearnedMatcherConfig {
  int width = 0, height = 0;                          // Network input size (both images).
  std::array<float, 3> mean{0.485f, 0.456f, 0.406f};  // RGB, on [0, 1] values.
  std::array<float, 3> std{0.229f, 0.224f, 0.225f};
  // "bicubic" (default; area when shrinking, approximating PIL's antialias),
  // "bilinear" or "area".
  std::string resize = "bicubic";
  // true: one call returns batch 2 (A->B, B->A); false: forward(a, b) and forward(b, a).
  bool symmetric = false;
  // RoMa's low-resolution attenuation factor; > 0 needs the third output.
  float attenuation = 0.0f;
  float sample_threshold = 0.05f;
};

// Throws Error naming the file for a missing file, bad JSON or bad values.
LearnedMatcherConfig ReadLearnedMatcherConfig(const std::filesystem::path& path);

// BGR/grey 8-bit image -> CV_32FC3 RGB at the config size, ImageNet-normalised.
cv::Mat PrepareNetworkInput(const cv::Mat& image, const LearnedMatcherConfig& config);

// Raw outputs for one direction: flow CV_32FC2 (normalised B coordinates,
// x then y, pixel centres at ±(1 - 1/W)), certainty logits CV_32F of the same
// size, optional coarse logits CV_32F of any size (empty = none).
struct NetworkDirection {
  cv::Mat flow, logits, coarse_logits;
};

// RoMa's match() post-processing, then conversion into our DenseWarp on the
// network's output grid, warps in the other image's ORIGINAL pixels (corner
// convention = COLMAP). Pixel thresholds refer to config.width input pixels.
DenseWarp PostprocessNetworkOutput(const NetworkDirection& ab, const NetworkDirection& ba,
                                   const LearnedMatcherConfig& config, cv::Size original_a,
                                   cv::Size original_b);

// Bilinear resize with PyTorch's align_corners=False semantics (used for the
// coarse-certainty upsampling).
cv::Mat ResizeBilinearHalfPixel(const cv::Mat& src, cv::Size size);

// True when this build has the LibTorch plug-in.
bool HaveTorchMatcher();

// Loads model_path (TorchScript) and model_path + ".json". Throws Error when
// the build has no LibTorch or the files are unusable.
std::unique_ptr<DenseMatcher> CreateTorchScriptMatcher(const std::filesystem::path& model_path,
                                                       int num_threads);

}  // namespace densesfm
