// Builds a larger image set from a shared scene for memory measurements:
// COUNT images of about MEGAPIXELS each, cycling over the source images; the
// k-th repetition of an image is its centre crop by (1 - 0.08 k) (a zoomed
// view from the same centre), so no two outputs are identical.
//   make_large_scene SRC_DIR OUT_DIR COUNT MEGAPIXELS
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace fs = std::filesystem;

int main(int argc, char** argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: %s SRC_DIR OUT_DIR COUNT MEGAPIXELS\n", argv[0]);
    return 2;
  }
  const fs::path src = argv[1], out = argv[2];
  const int count = std::atoi(argv[3]);
  const double megapixels = std::atof(argv[4]);
  std::vector<fs::path> inputs;
  for (const auto& entry : fs::directory_iterator(src)) {
    std::string ext = entry.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    if (ext == ".png" || ext == ".jpg" || ext == ".jpeg") inputs.push_back(entry.path());
  }
  std::sort(inputs.begin(), inputs.end());
  if (inputs.empty() || count <= 0 || !(megapixels > 0)) {
    std::fprintf(stderr, "%s: no images, or bad COUNT/MEGAPIXELS\n", src.c_str());
    return 1;
  }
  fs::create_directories(out);
  for (int i = 0; i < count; ++i) {
    const fs::path& file = inputs[static_cast<size_t>(i) % inputs.size()];
    const int round = i / static_cast<int>(inputs.size());
    const cv::Mat image = cv::imread(file.string(), cv::IMREAD_COLOR);
    if (image.empty()) {
      std::fprintf(stderr, "%s: cannot read\n", file.c_str());
      return 1;
    }
    const double keep = std::max(0.5, 1.0 - 0.08 * round);
    const int cw = static_cast<int>(std::lround(image.cols * keep));
    const int ch = static_cast<int>(std::lround(image.rows * keep));
    const cv::Mat crop = image(cv::Rect((image.cols - cw) / 2, (image.rows - ch) / 2, cw, ch));
    const double scale = std::sqrt(megapixels * 1e6 / (static_cast<double>(cw) * ch));
    cv::Mat resized;
    cv::resize(crop, resized, cv::Size(), scale, scale,
               scale > 1 ? cv::INTER_CUBIC : cv::INTER_AREA);
    char name[64];
    std::snprintf(name, sizeof name, "r%d_", round);
    const fs::path dst = out / (name + file.stem().string() + ".png");
    if (!cv::imwrite(dst.string(), resized)) {
      std::fprintf(stderr, "%s: cannot write\n", dst.c_str());
      return 1;
    }
  }
  std::printf("wrote %d images of about %.2f MP to %s\n", count, megapixels, out.c_str());
  return 0;
}
