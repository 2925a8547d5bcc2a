#include "densesfm/matching/learned_matcher.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

void CheckDirection(const NetworkDirection& d, const char* name) {
  if (d.flow.empty() || d.flow.type() != CV_32FC2 || d.logits.type() != CV_32F ||
      d.logits.size() != d.flow.size()) {
    ThrowError("learned matcher: {} output must be flow (H, W, 2) and logits (H, W) float32", name);
  }
  if (!d.coarse_logits.empty() && d.coarse_logits.type() != CV_32F) {
    ThrowError("learned matcher: {} coarse certainty must be float32", name);
  }
}

// Steps 1-3 of RoMa's match() and the pixel conversion for one direction.
void Postprocess(const NetworkDirection& d, float attenuation, cv::Size target_original,
                 cv::Mat* warp, cv::Mat* cert) {
  cv::Mat logits = d.logits.clone();
  if (attenuation > 0.f && !d.coarse_logits.empty()) {
    const cv::Mat low = ResizeBilinearHalfPixel(d.coarse_logits, logits.size());
    for (int y = 0; y < logits.rows; ++y) {
      float* row = logits.ptr<float>(y);
      const float* lrow = low.ptr<float>(y);
      // Only confident "no" at the coarse level lowers the fine certainty.
      for (int x = 0; x < logits.cols; ++x) {
        if (lrow[x] < 0.f) row[x] -= attenuation * lrow[x];
      }
    }
  }
  *warp = cv::Mat(d.flow.size(), CV_32FC2);
  *cert = cv::Mat(d.flow.size(), CV_32F);
  const float half_w = 0.5f * static_cast<float>(target_original.width);
  const float half_h = 0.5f * static_cast<float>(target_original.height);
  for (int y = 0; y < d.flow.rows; ++y) {
    const cv::Vec2f* f = d.flow.ptr<cv::Vec2f>(y);
    const float* l = logits.ptr<float>(y);
    cv::Vec2f* w = warp->ptr<cv::Vec2f>(y);
    float* c = cert->ptr<float>(y);
    for (int x = 0; x < d.flow.cols; ++x) {
      float fx = f[x][0], fy = f[x][1];
      float certainty = 1.f / (1.f + std::exp(-l[x]));
      if (!(std::abs(fx) <= 1.f && std::abs(fy) <= 1.f)) certainty = 0.f;  // Also NaN.
      if (std::isnan(fx) || std::isnan(fy)) {
        w[x] = cv::Vec2f(std::numeric_limits<float>::quiet_NaN(),
                         std::numeric_limits<float>::quiet_NaN());
        c[x] = 0.f;
        continue;
      }
      fx = std::clamp(fx, -1.f, 1.f);
      fy = std::clamp(fy, -1.f, 1.f);
      // Corner convention: -1 is the left edge, so pixel i's centre is i + 0.5.
      w[x] = cv::Vec2f(half_w * (fx + 1.f), half_h * (fy + 1.f));
      c[x] = certainty;
    }
  }
}

}  // namespace

LearnedMatcherConfig ReadLearnedMatcherConfig(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    ThrowError("{}: learned-matcher sidecar not found", path.string());
  }
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(ReadFileToString(path));
  } catch (const nlohmann::json::exception& e) {
    ThrowError("{}: invalid JSON ({})", path.string(), e.what());
  }
  if (!j.is_object()) ThrowError("{}: expected a JSON object", path.string());
  LearnedMatcherConfig c;
  try {
    if (!j.contains("width") || !j.contains("height")) {
      ThrowError("{}: 'width' and 'height' (network input size) are required", path.string());
    }
    c.width = j.at("width").get<int>();
    c.height = j.at("height").get<int>();
    if (j.contains("mean")) c.mean = j.at("mean").get<std::array<float, 3>>();
    if (j.contains("std")) c.std = j.at("std").get<std::array<float, 3>>();
    c.resize = j.value("resize", c.resize);
    c.symmetric = j.value("symmetric", c.symmetric);
    c.attenuation = j.value("attenuation", c.attenuation);
    c.sample_threshold = j.value("sample_threshold", c.sample_threshold);
  } catch (const nlohmann::json::exception& e) {
    ThrowError("{}: bad value ({})", path.string(), e.what());
  }
  if (c.width < 8 || c.height < 8 || c.width > 8192 || c.height > 8192) {
    ThrowError("{}: width/height must be in [8, 8192], got {}x{}", path.string(), c.width,
               c.height);
  }
  for (float s : c.std) {
    if (!(s > 0.f)) ThrowError("{}: 'std' entries must be positive", path.string());
  }
  if (c.resize != "bicubic" && c.resize != "bilinear" && c.resize != "area") {
    ThrowError("{}: 'resize' must be bicubic, bilinear or area, got '{}'", path.string(), c.resize);
  }
  if (!(c.attenuation >= 0.f)) ThrowError("{}: 'attenuation' must be >= 0", path.string());
  if (!(c.sample_threshold >= 0.f && c.sample_threshold <= 1.f)) {
    ThrowError("{}: 'sample_threshold' must be in [0, 1]", path.string());
  }
  return c;
}

cv::Mat PrepareNetworkInput(const cv::Mat& image, const LearnedMatcherConfig& config) {
  cv::Mat rgb;
  if (image.channels() == 1) {
    cv::cvtColor(image, rgb, cv::COLOR_GRAY2RGB);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, rgb, cv::COLOR_BGRA2RGB);
  } else {
    cv::cvtColor(image, rgb, cv::COLOR_BGR2RGB);
  }
  const cv::Size size(config.width, config.height);
  if (rgb.size() != size) {
    const bool shrink = size.width < rgb.cols || size.height < rgb.rows;
    int filter = cv::INTER_CUBIC;
    if (config.resize == "bilinear") filter = cv::INTER_LINEAR;
    if (config.resize == "area" || (config.resize == "bicubic" && shrink)) filter = cv::INTER_AREA;
    cv::resize(rgb, rgb, size, 0, 0, filter);
  }
  cv::Mat f;
  rgb.convertTo(f, CV_32FC3, 1.0 / 255.0);
  const cv::Scalar mean(config.mean[0], config.mean[1], config.mean[2]);
  const cv::Scalar inv_std(1.0 / config.std[0], 1.0 / config.std[1], 1.0 / config.std[2]);
  cv::subtract(f, mean, f);
  cv::multiply(f, inv_std, f);
  return f;
}

cv::Mat ResizeBilinearHalfPixel(const cv::Mat& src, cv::Size size) {
  CV_Assert(src.type() == CV_32F && !src.empty());
  cv::Mat out(size, CV_32F);
  const double sx = static_cast<double>(src.cols) / size.width;
  const double sy = static_cast<double>(src.rows) / size.height;
  for (int y = 0; y < size.height; ++y) {
    // PyTorch clamps negative source coordinates to 0 (align_corners=False).
    const double v = std::max((y + 0.5) * sy - 0.5, 0.0);
    const int y0 = std::min(static_cast<int>(v), src.rows - 1);
    const int y1 = std::min(y0 + 1, src.rows - 1);
    const float fy = static_cast<float>(v - y0);
    for (int x = 0; x < size.width; ++x) {
      const double u = std::max((x + 0.5) * sx - 0.5, 0.0);
      const int x0 = std::min(static_cast<int>(u), src.cols - 1);
      const int x1 = std::min(x0 + 1, src.cols - 1);
      const float fx = static_cast<float>(u - x0);
      const float top = src.at<float>(y0, x0) * (1 - fx) + src.at<float>(y0, x1) * fx;
      const float bottom = src.at<float>(y1, x0) * (1 - fx) + src.at<float>(y1, x1) * fx;
      out.at<float>(y, x) = top * (1 - fy) + bottom * fy;
    }
  }
  return out;
}

DenseWarp PostprocessNetworkOutput(const NetworkDirection& ab, const NetworkDirection& ba,
                                   const LearnedMatcherConfig& config, cv::Size original_a,
                                   cv::Size original_b) {
  CheckDirection(ab, "A->B");
  CheckDirection(ba, "B->A");
  DenseWarp warp;
  warp.original_a = original_a;
  warp.original_b = original_b;
  warp.grid_a = ab.flow.size();
  warp.grid_b = ba.flow.size();
  // Both images go through the network at config.width: that is the
  // "matching resolution" the NMS radius and mutual check are given in.
  warp.match_pixel_a = static_cast<double>(original_a.width) / config.width;
  warp.match_pixel_b = static_cast<double>(original_b.width) / config.width;
  Postprocess(ab, config.attenuation, original_b, &warp.warp_ab, &warp.cert_ab);
  Postprocess(ba, config.attenuation, original_a, &warp.warp_ba, &warp.cert_ba);
  return warp;
}

}  // namespace densesfm
