#include "densesfm/refinement/feature_map.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <opencv2/imgproc.hpp>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

constexpr int kDaisyOrientations = 8;
constexpr int kDaisyRingPoints = 4;

cv::Mat Blur(const cv::Mat& image, double sigma) {
  cv::Mat out;
  cv::GaussianBlur(image, out, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
  return out;
}

// Derivative of the order (dx, dy) with unit-gain central differences.
cv::Mat Derivative(const cv::Mat& image, int dx, int dy) {
  cv::Mat out;
  // The 3x3 Sobel kernels are 8x (first order) and 4x (second order) the
  // derivative of the [1 2 1]-smoothed image.
  const double scale = (dx + dy == 1) ? 1.0 / 8.0 : 1.0 / 4.0;
  cv::Sobel(image, out, CV_32F, dx, dy, 3, scale, 0.0, cv::BORDER_REFLECT);
  return out;
}

cv::Mat ToGrey(const cv::Mat& image) {
  cv::Mat grey;
  if (image.channels() == 1) {
    grey = image;
  } else if (image.channels() == 3) {
    cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  } else {
    cv::cvtColor(image, grey, cv::COLOR_BGRA2GRAY);
  }
  cv::Mat out;
  const double scale = image.depth() == CV_8U    ? 1.0 / 255.0
                       : image.depth() == CV_16U ? 1.0 / 65535.0
                                                 : 1.0;
  grey.convertTo(out, CV_32F, scale);
  return out;
}

std::vector<cv::Mat> IntensityGradientChannels(const cv::Mat& grey, double base) {
  std::vector<cv::Mat> channels;
  constexpr double kStep = 1.5;
  double sigma = base;
  cv::Mat blurred = Blur(grey, sigma);
  for (int s = 0; s < 5; ++s) {
    const cv::Mat coarser = Blur(grey, sigma * kStep);
    channels.push_back(blurred - coarser);
    // sigma * derivative is invariant to the scale of the structure.
    channels.push_back(Derivative(blurred, 1, 0) * sigma);
    channels.push_back(Derivative(blurred, 0, 1) * sigma);
    blurred = coarser;
    sigma *= kStep;
  }
  channels.push_back(Blur(grey, base) - Blur(grey, 8.0 * sigma));
  return channels;
}

std::vector<cv::Mat> LocalJetChannels(const cv::Mat& grey, double base) {
  std::vector<cv::Mat> channels;
  for (const double factor : {1.5, 3.0, 6.0}) {
    const double sigma = base * factor;
    const cv::Mat blurred = Blur(grey, sigma);
    channels.push_back(blurred - Blur(grey, 2.0 * sigma));
    channels.push_back(Derivative(blurred, 1, 0) * sigma);
    channels.push_back(Derivative(blurred, 0, 1) * sigma);
    channels.push_back(Derivative(blurred, 2, 0) * (sigma * sigma));
    channels.push_back(Derivative(blurred, 1, 1) * (sigma * sigma));
    channels.push_back(Derivative(blurred, 0, 2) * (sigma * sigma));
  }
  return channels;
}

// One output channel: channel(x, y) = maps[map](x + dx, y + dy), reflected at
// the border. DAISY's ring samples are shifted views of 8 pooled maps; reading
// them in place instead of as 32 shifted copies keeps 16 instead of 48 float
// images alive (1.2 GB -> 0.4 GB for a 6 MP image, per thread).
struct ChannelSource {
  int map = 0;
  int dx = 0;
  int dy = 0;
};

struct Channels {
  std::vector<cv::Mat> maps;
  std::vector<ChannelSource> sources;
};

Channels Unshifted(std::vector<cv::Mat> maps) {
  Channels channels;
  for (size_t m = 0; m < maps.size(); ++m) channels.sources.push_back({static_cast<int>(m), 0, 0});
  channels.maps = std::move(maps);
  return channels;
}

Channels DaisyChannels(const cv::Mat& grey, double base) {
  const cv::Mat smooth = Blur(grey, 0.5 * base);
  const cv::Mat gx = Derivative(smooth, 1, 0);
  const cv::Mat gy = Derivative(smooth, 0, 1);
  const double centre_sigma = 1.5 * base;
  const double ring_sigma = 2.5 * base;
  const int ring_radius = static_cast<int>(std::lround(4.0 * base));
  Channels channels;
  channels.maps.resize(2 * kDaisyOrientations);  // Centre maps, then ring maps.
  for (int o = 0; o < kDaisyOrientations; ++o) {
    const double angle = 2.0 * std::numbers::pi * o / kDaisyOrientations;
    cv::Mat directional = gx * std::cos(angle) + gy * std::sin(angle);
    directional = cv::max(directional, 0.0);
    channels.maps[o] = Blur(directional, centre_sigma);
    channels.maps[kDaisyOrientations + o] = Blur(directional, ring_sigma);
    channels.sources.push_back({o, 0, 0});
  }
  const int offsets[kDaisyRingPoints][2] = {
      {ring_radius, 0}, {0, ring_radius}, {-ring_radius, 0}, {0, -ring_radius}};
  for (const auto& offset : offsets) {
    for (int o = 0; o < kDaisyOrientations; ++o) {
      channels.sources.push_back({kDaisyOrientations + o, offset[0], offset[1]});
    }
  }
  return channels;
}

}  // namespace

std::string_view FeatureMapTypeName(FeatureMapType type) {
  switch (type) {
    case FeatureMapType::kIntensityGradient: return "intensity_gradient";
    case FeatureMapType::kLocalJet: return "local_jet";
    case FeatureMapType::kDaisy: return "daisy";
  }
  return "unknown";
}

FeatureMapType FeatureMapTypeFromName(std::string_view name) {
  for (const FeatureMapType type :
       {FeatureMapType::kIntensityGradient, FeatureMapType::kLocalJet, FeatureMapType::kDaisy}) {
    if (FeatureMapTypeName(type) == name) return type;
  }
  ThrowError("unknown feature map type '{}' (intensity_gradient, local_jet, daisy)", name);
}

int FeatureMapOptions::NumChannels() const {
  switch (type) {
    case FeatureMapType::kIntensityGradient: return 16;
    case FeatureMapType::kLocalJet: return 18;
    case FeatureMapType::kDaisy: return kDaisyOrientations * (1 + kDaisyRingPoints);
  }
  return 0;
}

void FeatureMapOptions::Check() const {
  DENSESFM_CHECK_OPTION("feature map", base_sigma >= 0.25 && base_sigma <= 16.0);
  DENSESFM_CHECK_OPTION("feature map", NumChannels() > 0);
  DENSESFM_CHECK_OPTION("feature map", max_image_size == 0 || max_image_size >= 16);
}

void FeatureMap::SetImageSize(int image_width, int image_height) {
  if (image_width <= 0 || image_height <= 0) {
    ThrowError("feature map: invalid image size {}x{}", image_width, image_height);
  }
  scale_x_ = static_cast<double>(width_) / image_width;
  scale_y_ = static_cast<double>(height_) / image_height;
}

FeatureMap::FeatureMap(int width, int height, int channels)
    : width_(width), height_(height), channels_(channels),
      codes_(
          static_cast<size_t>(width) * static_cast<size_t>(height) * static_cast<size_t>(channels),
          0),
      scales_(static_cast<size_t>(width) * static_cast<size_t>(height), 0.0f) {}

void FeatureMap::SetPixel(int col, int row, const float* values) {
  const size_t index = Index(col, row);
  float max_abs = 0.0f;
  for (int c = 0; c < channels_; ++c) max_abs = std::max(max_abs, std::abs(values[c]));
  signed char* codes = &codes_[index * static_cast<size_t>(channels_)];
  if (!(max_abs > 0.0f)) {
    std::fill(codes, codes + channels_, static_cast<signed char>(0));
    scales_[index] = 0.0f;
    return;
  }
  const float to_code = 127.0f / max_abs;
  for (int c = 0; c < channels_; ++c) {
    codes[c] = static_cast<signed char>(std::lround(values[c] * to_code));
  }
  scales_[index] = max_abs / 127.0f;
}

void FeatureMap::GetPixel(int col, int row, float* out) const {
  const size_t index = Index(col, row);
  const signed char* codes = &codes_[index * static_cast<size_t>(channels_)];
  const float scale = scales_[index];
  for (int c = 0; c < channels_; ++c) out[c] = scale * static_cast<float>(codes[c]);
}

void FeatureMap::Sample(double x, double y, float* out) const {
  // COLMAP -> OpenCV pixel indices.
  const double u = std::clamp(x - 0.5, 0.0, static_cast<double>(width_ - 1));
  const double v = std::clamp(y - 0.5, 0.0, static_cast<double>(height_ - 1));
  const int c0 = std::min(static_cast<int>(u), width_ - 1);
  const int r0 = std::min(static_cast<int>(v), height_ - 1);
  const int c1 = std::min(c0 + 1, width_ - 1);
  const int r1 = std::min(r0 + 1, height_ - 1);
  const float fu = static_cast<float>(u - c0);
  const float fv = static_cast<float>(v - r0);
  // The per-pixel scales fold into the bilinear weights.
  const size_t i00 = Index(c0, r0), i01 = Index(c1, r0), i10 = Index(c0, r1), i11 = Index(c1, r1);
  const float w00 = (1.0f - fu) * (1.0f - fv) * scales_[i00];
  const float w01 = fu * (1.0f - fv) * scales_[i01];
  const float w10 = (1.0f - fu) * fv * scales_[i10];
  const float w11 = fu * fv * scales_[i11];
  const auto stride = static_cast<size_t>(channels_);
  const signed char* p00 = &codes_[i00 * stride];
  const signed char* p01 = &codes_[i01 * stride];
  const signed char* p10 = &codes_[i10 * stride];
  const signed char* p11 = &codes_[i11 * stride];
  for (int c = 0; c < channels_; ++c) {
    out[c] = w00 * static_cast<float>(p00[c]) + w01 * static_cast<float>(p01[c]) +
             w10 * static_cast<float>(p10[c]) + w11 * static_cast<float>(p11[c]);
  }
}

FeatureMap ComputeFeatureMap(const FeatureMapOptions& options, const cv::Mat& image) {
  options.Check();
  if (image.empty()) ThrowError("feature map: empty image");
  const int depth = image.depth();
  if ((depth != CV_8U && depth != CV_16U && depth != CV_32F) ||
      (image.channels() != 1 && image.channels() != 3 && image.channels() != 4)) {
    ThrowError("feature map: unsupported image type {} (need 8U/16U/32F with 1, 3 or 4 channels)",
               image.type());
  }
  cv::Mat grey = ToGrey(image);
  const int longest_side = std::max(image.cols, image.rows);
  if (options.max_image_size > 0 && longest_side > options.max_image_size) {
    const double factor = static_cast<double>(options.max_image_size) / longest_side;
    const cv::Size size(std::max(1, static_cast<int>(std::lround(image.cols * factor))),
                        std::max(1, static_cast<int>(std::lround(image.rows * factor))));
    cv::Mat small;
    cv::resize(grey, small, size, 0.0, 0.0, cv::INTER_AREA);
    grey = small;
  }
  Channels channels;
  switch (options.type) {
    case FeatureMapType::kIntensityGradient:
      channels = Unshifted(IntensityGradientChannels(grey, options.base_sigma));
      break;
    case FeatureMapType::kLocalJet:
      channels = Unshifted(LocalJetChannels(grey, options.base_sigma));
      break;
    case FeatureMapType::kDaisy: channels = DaisyChannels(grey, options.base_sigma); break;
  }
  const std::vector<ChannelSource>& sources = channels.sources;
  const int num_channels = static_cast<int>(sources.size());
  const int width = grey.cols, height = grey.rows;
  FeatureMap map(width, height, num_channels);
  std::vector<const float*> rows(sources.size());
  std::vector<float> pixel(sources.size());
  float* out = pixel.data();
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < num_channels; ++c) {
      const int row = cv::borderInterpolate(r + sources[c].dy, height, cv::BORDER_REFLECT);
      rows[c] = channels.maps[static_cast<size_t>(sources[c].map)].ptr<float>(row);
    }
    for (int col = 0; col < width; ++col) {
      float mean = 0.0f;
      for (int c = 0; c < num_channels; ++c) {
        int x = col + sources[c].dx;
        if (x < 0 || x >= width) x = cv::borderInterpolate(x, width, cv::BORDER_REFLECT);
        out[c] = rows[c][x];
        mean += out[c];
      }
      mean = options.center_channels ? mean / static_cast<float>(num_channels) : 0.0f;
      float norm2 = 0.0f;
      for (int c = 0; c < num_channels; ++c) {
        out[c] -= mean;
        norm2 += out[c] * out[c];
      }
      // The floor keeps flat regions near zero instead of amplifying noise.
      const float scale = 1.0f / std::sqrt(norm2 + 1e-8f);
      for (int c = 0; c < num_channels; ++c) out[c] *= scale;
      map.SetPixel(col, r, out);
    }
  }
  map.SetImageSize(image.cols, image.rows);
  return map;
}

}  // namespace densesfm
