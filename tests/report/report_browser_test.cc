// Opens a report in Debian's headless Chromium: the page must initialise
// without any error or warning on the console, and its 3D canvas must show
// the model (checked in the page itself and on a screenshot).

#include <cstdlib>
#include <iostream>
#include <regex>
#include <set>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "densesfm/report/report.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/atomic_file.h"
#include "report_test_model.h"

namespace densesfm {
namespace {

namespace fs = std::filesystem;

// $DENSESFM_CHROMIUM or chromium on PATH; empty when absent.
fs::path FindChromium() {
  if (const char* env = std::getenv("DENSESFM_CHROMIUM"); env != nullptr && *env != '\0')
    return env;
  const char* path = std::getenv("PATH");
  std::string dirs = path ? path : "";
  size_t start = 0;
  while (start <= dirs.size()) {
    const size_t end = std::min(dirs.find(':', start), dirs.size());
    for (const char* name : {"chromium", "chromium-browser"}) {
      const fs::path candidate = fs::path(dirs.substr(start, end - start)) / name;
      if (!candidate.parent_path().empty() && fs::exists(candidate)) return candidate;
    }
    start = end + 1;
  }
  return {};
}

std::string Quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

// Runs headless Chromium on the page with `mode` (--dump-dom or --screenshot=...).
int RunChromium(const fs::path& chromium, const fs::path& page, const std::string& mode,
                const fs::path& out, const fs::path& log) {
  // A fresh profile per run, so nothing from an earlier run is reused.
  const fs::path profile = out.string() + ".profile";
  fs::remove_all(profile);
  // SwiftShader gives WebGL without a GPU; recent Chromium only uses it when asked.
  const std::string command =
      "timeout 120 " + Quote(chromium.string()) +
      " --headless --no-sandbox --disable-gpu --disable-quic --no-first-run"
      " --disable-background-networking --disable-component-update --disable-sync"
      " --use-angle=swiftshader --enable-unsafe-swiftshader"
      " --user-data-dir=" +
      Quote(profile.string()) + " --enable-logging=stderr --v=0 --window-size=1000,700 " + mode +
      " " + Quote("file://" + fs::absolute(page).string()) + " > " + Quote(out.string()) + " 2> " +
      Quote(log.string());
  return std::system(command.c_str());
}

std::string Attribute(const std::string& dom, const std::string& name) {
  std::smatch match;
  if (std::regex_search(dom, match, std::regex(name + "=\"([^\"]*)\""))) return match[1];
  return "";
}

TEST(ReportBrowser, LoadsWithoutErrorsAndDrawsTheModel) {
  const fs::path chromium = FindChromium();
  if (chromium.empty()) {
    // CI installs chromium (scripts/install-deps.sh), so there it must not skip.
    if (std::getenv("CI") != nullptr) FAIL() << "chromium not found on PATH";
    GTEST_SKIP() << "chromium not found on PATH (scripts/install-deps.sh installs it)";
  }
  const fs::path dir = testing::MakeScratchDir();
  const fs::path page = dir / "report.html";
  WriteFileAtomically(dir / "summary.json", R"({
    "version": "test", "registered_images": 8, "num_images": 8,
    "stages": [{"name": "matching", "wall_seconds": 4.5, "peak_rss_mb": 512},
               {"name": "refinement", "wall_seconds": 9.0, "peak_rss_mb": 700}],
    "track_length_histogram_before_extension": {"2": 30, "3": 20, "4": 5},
    "track_length_histogram_after_extension": {"2": 10, "3": 25, "4": 30, "5": 12},
    "reprojection_error_per_iteration": [0.15, 0.56, 0.41],
    "reprojection_error": [
      {"stage": "initial", "mean_px": 0.15, "observations": 9000},
      {"stage": "extended", "mean_px": 0.56, "observations": 30000, "observations_added": 21000},
      {"stage": "refined-1", "mean_px": 0.41, "observations": 29000,
       "same_observations": {"count": 28900, "before_px": 0.581, "after_px": 0.407}}],
    "camera_setup": [
      {"camera_id": 1, "width": 640, "height": 480, "images": 8, "focal_px": 888.89,
       "focal_source": "exif-35mm", "exif_image": "a.jpg", "exif_make": "Canon",
       "exif_model": "Canon EOS 6D"}],
    "options": {"seed": 1}})");
  const Reconstruction model = testing::MakeReportTestModel();
  WriteReport(dir / "summary.json", model, page);

  // One run gives both the DOM after load (markers written by the page) and a screenshot.
  const fs::path dom_path = dir / "dom.html", log_path = dir / "chromium.log";
  const fs::path png = dir / "screenshot.png";
  ASSERT_EQ(RunChromium(chromium, page, "--dump-dom --screenshot=" + Quote(png.string()), dom_path,
                        log_path),
            0)
      << ReadFileToString(log_path);
  const std::string dom = ReadFileToString(dom_path);
  const std::string log = ReadFileToString(log_path);
  EXPECT_EQ(Attribute(dom, "data-report-status"), "ok") << log;
  EXPECT_EQ(Attribute(dom, "data-report-errors"), "") << log;
  EXPECT_EQ(log.find("Uncaught"), std::string::npos) << log;
  const std::string drawn = Attribute(dom, "data-canvas-drawn-pixels");
  ASSERT_FALSE(drawn.empty()) << log;
  EXPECT_GT(std::stol(drawn), 2000) << "canvas nearly blank";
  // Every plot rendered.
  size_t charts = 0;
  for (size_t pos = dom.find("<svg class=\"chart\""); pos != std::string::npos;
       pos = dom.find("<svg class=\"chart\"", pos + 1)) {
    ++charts;
  }
  EXPECT_EQ(charts, 4u);
  EXPECT_NE(dom.find("Showing all " + std::to_string(model.Points3D().size()) + " points."),
            std::string::npos);
  // The error plot names the stages and says what each changed.
  EXPECT_NE(dom.find("Reprojection error by stage"), std::string::npos);
  EXPECT_NE(dom.find("<td>+21,000 added</td>"), std::string::npos);
  EXPECT_NE(dom.find("0.581 → 0.407 px on 28,900"), std::string::npos);
  // The camera table: each camera's starting focal length and where it came from.
  EXPECT_NE(dom.find("Camera setup"), std::string::npos);
  EXPECT_NE(dom.find("<td>888.9 px</td><td>exif-35mm</td><td>a.jpg (Canon EOS 6D)</td>"),
            std::string::npos);

  // The screenshot: the canvas area has many colours and drawn pixels, not one colour.
  const std::string rect = Attribute(dom, "data-canvas-rect");
  std::smatch m;
  ASSERT_TRUE(std::regex_match(rect, m, std::regex(R"((-?\d+),(-?\d+),(\d+),(\d+))"))) << rect;
  const cv::Mat image = cv::imread(png.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty()) << "no screenshot";
  const cv::Rect canvas =
      cv::Rect(std::stoi(m[1]), std::stoi(m[2]), std::stoi(m[3]), std::stoi(m[4])) &
      cv::Rect(0, 0, image.cols, image.rows);
  ASSERT_GT(canvas.area(), 100000) << "canvas not on the screenshot";
  std::set<int> colours;
  const cv::Vec3i background(0x25, 0x1e, 0x1b);  // The viewer's clear colour #1b1e25, as BGR.
  int foreground = 0, clear = 0;
  for (int y = canvas.y; y < canvas.y + canvas.height; ++y) {
    for (int x = canvas.x; x < canvas.x + canvas.width; ++x) {
      const cv::Vec3b p = image.at<cv::Vec3b>(y, x);
      colours.insert(p[0] << 16 | p[1] << 8 | p[2]);
      const double difference = cv::norm(cv::Vec3i(p) - background, cv::NORM_L1);
      foreground += difference > 30 ? 1 : 0;
      clear += difference < 4 ? 1 : 0;
    }
  }
  EXPECT_GT(colours.size(), 50u);
  EXPECT_GT(foreground, 2000);
  // Mostly background: the rectangle really is the 3D view.
  EXPECT_GT(clear, canvas.area() / 2);
  std::cout << "canvas " << canvas << ": " << colours.size() << " colours, " << foreground
            << " drawn pixels (page counted " << drawn << ")\n";
  if (const char* keep = std::getenv("DENSESFM_KEEP_SCREENSHOT"); keep != nullptr && *keep) {
    fs::copy_file(png, keep, fs::copy_options::overwrite_existing);
    fs::copy_file(page, fs::path(keep).replace_extension(".html"),
                  fs::copy_options::overwrite_existing);
  }
}

}  // namespace
}  // namespace densesfm
