#include "densesfm/matching/image_loader.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <spdlog/spdlog.h>

#include "densesfm/matching/epipm.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/jpeg_structure.h"

namespace densesfm {

cv::Mat ToBgr8(const cv::Mat& image) {
  if (image.empty()) return image;
  cv::Mat eight;
  switch (image.depth()) {
    case CV_8U: eight = image; break;
    case CV_16U: image.convertTo(eight, CV_8U, 1.0 / 257.0); break;
    case CV_32F:
    case CV_64F: image.convertTo(eight, CV_8U, 255.0); break;
    default: {
      double lo, hi;
      cv::minMaxLoc(image.reshape(1), &lo, &hi);
      image.convertTo(eight, CV_8U, hi > lo ? 255.0 / (hi - lo) : 1.0,
                      hi > lo ? -lo * 255.0 / (hi - lo) : 0.0);
    }
  }
  cv::Mat bgr;
  switch (eight.channels()) {
    case 1: cv::cvtColor(eight, bgr, cv::COLOR_GRAY2BGR); break;
    case 3: bgr = eight; break;
    case 4: cv::cvtColor(eight, bgr, cv::COLOR_BGRA2BGR); break;
    default: return cv::Mat();
  }
  return bgr;
}

std::optional<MatchImage> LoadMatchImage(const std::filesystem::path& image_dir,
                                         const std::string& name, int max_image_size) {
  const std::filesystem::path path = image_dir / name;
  // libjpeg decodes a truncated JPEG with grey filler and no error.
  if (HasJpegExtension(name)) {
    std::error_code ec;
    if (std::filesystem::is_regular_file(path, ec)) {
      if (const auto problem = JpegStructureProblem(ReadFileToString(path))) {
        spdlog::warn("{}: JPEG {}; its pairs are skipped", path.string(), *problem);
        return std::nullopt;
      }
    }
  }
  cv::Mat raw;
  try {
    // Not IMREAD_UNCHANGED: that ignores the EXIF orientation, which every
    // other reader of the image (listing, colours, splatting) applies.
    raw = cv::imread(path.string(), cv::IMREAD_ANYDEPTH | cv::IMREAD_ANYCOLOR);
  } catch (const cv::Exception& e) {
    spdlog::warn("{}: cannot decode image ({})", path.string(), e.err);
    return std::nullopt;
  }
  if (raw.empty()) {
    spdlog::warn("{}: missing, unreadable or corrupt image; its pairs are skipped", path.string());
    return std::nullopt;
  }
  const cv::Mat bgr = ToBgr8(raw);
  if (bgr.empty()) {
    spdlog::warn("{}: unsupported image layout ({} channels)", path.string(), raw.channels());
    return std::nullopt;
  }
  MatchImage image;
  image.name = name;
  image.original_size = bgr.size();
  image.image = ResizeForMatching(bgr, max_image_size);
  return image;
}

}  // namespace densesfm
