#pragma once
// Dense per-pixel descriptors for track refinement without trained weights.
// They stand in for the S2DNet hypercolumns of the paper (§3.3): each image
// is described once, every pixel by a float32 vector of unit L2 norm, and the
// matcher samples them bilinearly around keypoints.

#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

namespace densesfm {

// Measured on synthetic GT tracks (track_refinement_test.cc, Sweep): median
// query error after refinement from 1 px noise is 0.38 px (intensity
// gradient), 0.28 px (local jet) and 0.25 px (DAISY), so DAISY is the default:
// pooled orientation histograms are both distinctive and smooth enough for
// sub-pixel interpolation.
enum class FeatureMapType {
  // Multi-scale normalised intensity: difference of Gaussians and
  // scale-normalised gradients at 5 scales, plus a coarse local contrast (16).
  kIntensityGradient,
  // Local jet: scale-normalised Gaussian derivatives up to order 2 at 3 scales
  // plus difference of Gaussians (18).
  kLocalJet,
  // DAISY-like: rectified directional derivatives in 8 orientations, pooled
  // with a Gaussian at the centre and on a ring of 4 points (40).
  kDaisy,
};

std::string_view FeatureMapTypeName(FeatureMapType type);
// Throws Error for unknown names ("intensity_gradient", "local_jet", "daisy").
FeatureMapType FeatureMapTypeFromName(std::string_view name);

struct FeatureMapOptions {
  FeatureMapType type = FeatureMapType::kDaisy;
  // Pixels; all filter scales are multiples of it (larger images -> larger).
  // 0.7 measured best on the synthetic scenes (1.0: +10%, 1.5: +30% error):
  // smaller supports suffer less from perspective distortion between views.
  double base_sigma = 0.7;
  // Subtract each pixel's channel mean before normalising, so that cosine
  // similarities use the full [-1, 1] range (histograms are non-negative).
  bool center_channels = true;
  // Images whose longest side exceeds this are described downscaled to it
  // (0: always at full size). DFSfM refines ETH3D at a 1600 px longest side;
  // at Strecha's 3072 px the full-size maps cost 3.7x the pixels, and the
  // matcher's fixed windows (15 px) would then see less context.
  int max_image_size = 1600;

  int NumChannels() const;
  void Check() const;
};

// Row-major, channels interleaved. Stored as int8 codes with one float scale
// per pixel (44 B per pixel for DAISY instead of 160 B as float32, so 50
// images of 1 MP fit in 2.2 GB): value = code * scale, where scale =
// max |value| / 127, i.e. an error below 0.4 % of the largest channel, which
// did not change the refinement error measurably (track_refinement_test).
class FeatureMap {
 public:
  FeatureMap() = default;
  FeatureMap(int width, int height, int channels);

  int width() const { return width_; }
  int height() const { return height_; }
  // Map pixels per pixel of the described image (1 unless it was downscaled).
  double scale_x() const { return scale_x_; }
  double scale_y() const { return scale_y_; }
  // Records the size of the image the map describes (call after downscaling).
  void SetImageSize(int image_width, int image_height);
  // Between image pixel positions and map positions (COLMAP convention: the
  // corner of the image is the origin of both, so positions scale).
  double ToMapX(double x) const { return x * scale_x_; }
  double ToMapY(double y) const { return y * scale_y_; }
  double FromMapX(double x) const { return x / scale_x_; }
  double FromMapY(double y) const { return y / scale_y_; }
  int channels() const { return channels_; }
  bool empty() const { return codes_.empty(); }
  // Quantises channels() values into pixel (col, row) / reads them back.
  void SetPixel(int col, int row, const float* values);
  void GetPixel(int col, int row, float* out) const;
  size_t MemoryBytes() const { return codes_.size() + scales_.size() * sizeof(float); }

  // Bilinear sample at pixel position xy in the COLMAP convention (centre of
  // the top-left pixel at (0.5, 0.5)); positions outside are clamped to the
  // border. Writes channels() floats; the result is not renormalised.
  void Sample(double x, double y, float* out) const;
  // True when xy (COLMAP convention) lies inside the image.
  bool Contains(double x, double y) const {
    return x >= 0.0 && y >= 0.0 && x <= width_ && y <= height_;
  }

 private:
  size_t Index(int col, int row) const {
    return static_cast<size_t>(row) * static_cast<size_t>(width_) + static_cast<size_t>(col);
  }

  int width_ = 0;
  int height_ = 0;
  int channels_ = 0;
  double scale_x_ = 1.0;
  double scale_y_ = 1.0;
  std::vector<signed char> codes_;
  std::vector<float> scales_;
};

// Image: CV_8U, CV_16U or CV_32F (values in [0, 1] for float), 1, 3 or 4
// channels (BGR order as OpenCV reads them). Throws Error for other types.
// The map is at the image's size, or downscaled per options.max_image_size
// (see FeatureMap::ToMapX and FromMapX).
FeatureMap ComputeFeatureMap(const FeatureMapOptions& options, const cv::Mat& image);

}  // namespace densesfm
