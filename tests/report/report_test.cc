#include "densesfm/report/report.h"

#include <cstring>
#include <functional>
#include <regex>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "densesfm/testing/testing.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"
#include "report_test_model.h"

namespace densesfm {
namespace {

using nlohmann::json;

json FullSummary() {
  return json::parse(R"({
    "version": "0.1.0-test",
    "stages": [{"name": "matching", "wall_seconds": 12.5, "peak_rss_mb": 800},
               {"name": "initial_sfm", "wall_seconds": 3.25, "peak_rss_mb": 650},
               {"name": "refinement", "wall_seconds": 30}],
    "registered_images": 8, "num_images": 9, "points": 544, "observations": 3000,
    "mean_track_length": 5.5,
    "track_length_histogram_before_extension": {"3": 5, "2": 10, "10": 1},
    "track_length_histogram_after_extension": {"2": 4, "3": 8, "4": 6},
    "reprojection_error_per_iteration": [1.5, 0.9, 0.7],
    "reprojection_error": [
      {"stage": "initial", "mean_px": 0.2, "observations": 1000, "unknown": 1},
      {"stage": "extended", "mean_px": 0.6, "observations": 3100, "observations_added": 2100},
      {"stage": "refined-1", "mean_px": null, "observations": 3000,
       "same_observations": {"count": 2990, "before_px": 0.61, "after_px": 0.42}}],
    "camera_setup": [
      {"camera_id": 1, "width": 640, "height": 480, "images": 5, "focal_px": 888.9,
       "focal_source": "exif-35mm", "exif_image": "a.jpg", "exif_make": "Canon",
       "exif_model": "Canon EOS 6D", "unreadable_exif": ["b.jpg: bad"]},
      {"camera_id": 2, "width": 480, "height": 640, "images": 4, "focal_px": 768,
       "focal_source": "default"}],
    "options": {"matcher": "roma", "seed": 7}
  })");
}

std::filesystem::path WriteSummary(const std::filesystem::path& dir, const std::string& text) {
  const std::filesystem::path path = dir / "summary.json";
  WriteFileAtomically(path, text);
  return path;
}

// The page's embedded data block.
json EmbeddedData(const std::string& html) {
  const std::string open = "<script id=\"report-data\" type=\"application/json\">";
  const size_t begin = html.find(open);
  EXPECT_NE(begin, std::string::npos);
  const size_t end = html.find("</script>", begin);
  return json::parse(html.substr(begin + open.size(), end - begin - open.size()));
}

std::vector<uint8_t> DecodeBase64(const std::string& text) {
  std::vector<uint8_t> out;
  uint32_t buffer = 0;
  int bits = 0;
  for (char c : text) {
    const char* pos =
        std::strchr("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/", c);
    if (c == '=' || pos == nullptr) break;
    buffer = (buffer << 6) |
             static_cast<uint32_t>(
                 pos - "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/");
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<uint8_t>((buffer >> bits) & 0xff));
    }
  }
  return out;
}

std::vector<float> DecodeFloats(const std::string& text) {
  const std::vector<uint8_t> bytes = DecodeBase64(text);
  std::vector<float> out(bytes.size() / sizeof(float));
  std::memcpy(out.data(), bytes.data(), out.size() * sizeof(float));
  return out;
}

TEST(Report, IsSelfContained) {
  const auto dir = testing::MakeScratchDir();
  const Reconstruction model = testing::MakeReportTestModel();
  const auto html_path = dir / "report.html";
  WriteReport(WriteSummary(dir, FullSummary().dump()), model, html_path);
  const std::string html = ReadFileToString(html_path);

  EXPECT_EQ(html.rfind("<!DOCTYPE html>", 0), 0u);
  // Nothing is fetched: no external scripts, styles, images, frames or imports.
  EXPECT_FALSE(std::regex_search(html, std::regex(R"(<script[^>]*\ssrc\s*=)", std::regex::icase)));
  EXPECT_FALSE(std::regex_search(
      html, std::regex(R"(<(link|img|iframe|object|embed)\b)", std::regex::icase)));
  EXPECT_FALSE(std::regex_search(
      html, std::regex(R"((src|href)\s*=\s*["']?\s*(https?:)?//)", std::regex::icase)));
  EXPECT_FALSE(
      std::regex_search(html, std::regex(R"(@import|url\(\s*["']?https?:)", std::regex::icase)));
  EXPECT_FALSE(std::regex_search(html, std::regex(R"(import\s*\(\s*["']https?:)")));
  // three.js itself is inlined (the UMD build defines the global THREE).
  EXPECT_NE(html.find("Copyright 2010-2023 Three.js Authors"), std::string::npos);
  EXPECT_NE(html.find("const e=\"149\""), std::string::npos);  // THREE.REVISION
  EXPECT_NE(html.find(".REVISION=e"), std::string::npos);
  EXPECT_GT(html.size(), 600000u);
  // No temporary files are left next to the output.
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    EXPECT_TRUE(entry.path().filename() == "report.html" ||
                entry.path().filename() == "summary.json")
        << entry.path();
  }
}

TEST(Report, EmbedsModelAndSummaryExactly) {
  const auto dir = testing::MakeScratchDir();
  const Reconstruction model = testing::MakeReportTestModel(6, 200);
  const std::string html = RenderReportHtml(WriteSummary(dir, FullSummary().dump()), model, {});
  const json data = EmbeddedData(html);

  ASSERT_GT(model.Points3D().size(), 100u);
  EXPECT_EQ(data["points_total"], model.Points3D().size());
  EXPECT_EQ(data["points_shown"], model.Points3D().size());
  const std::vector<float> positions = DecodeFloats(data["positions"]);
  ASSERT_EQ(positions.size(), 3 * model.Points3D().size());
  const std::vector<uint8_t> colors = DecodeBase64(data["colors"]);
  ASSERT_EQ(colors.size(), 3 * model.Points3D().size());
  const Eigen::Vector3d centre(data["centre"][0], data["centre"][1], data["centre"][2]);
  size_t i = 0;
  for (const auto& [id, point] : model.Points3D()) {
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(positions[3 * i + k], point.xyz[k] - centre[k], 1e-6);
      EXPECT_EQ(colors[3 * i + k], point.color[k]);
    }
    ++i;
  }
  EXPECT_TRUE(data["has_colors"]);

  // Per image: 10 segments (4 rays, 4 edges, 2 for the up triangle).
  const std::vector<float> frustums = DecodeFloats(data["frustums"]);
  EXPECT_EQ(frustums.size(), model.Images().size() * 10 * 2 * 3);
  // The first segment starts at the first camera's centre.
  const Eigen::Vector3d c0 = model.Images().begin()->second.ProjectionCenter() - centre;
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(frustums[k], c0[k], 1e-5);
  // Cameras have -y world as up (+y is down in this model).
  EXPECT_NEAR(data["up"][1].get<double>(), -1.0, 1e-9);

  ASSERT_EQ(data["images"].size(), model.Images().size());
  size_t j = 0;
  for (const auto& [id, image] : model.Images()) {
    EXPECT_EQ(data["images"][j]["id"], id);
    EXPECT_EQ(data["images"][j]["name"], image.name);
    EXPECT_EQ(data["images"][j]["observations"], image.NumPoints3D());
    EXPECT_GT(image.NumPoints3D(), 0u);
    ++j;
  }
  EXPECT_EQ(data["stats"]["observations"], model.NumObservations());
  EXPECT_NEAR(data["stats"]["mean_reprojection_error"].get<double>(), 0.0, 1e-9);

  const json& summary = data["summary"];
  EXPECT_EQ(summary["version"], "0.1.0-test");
  EXPECT_EQ(summary["track_length_histogram_before_extension"],
            json::parse("[[2,10],[3,5],[10,1]]"));
  EXPECT_EQ(summary["track_length_histogram_after_extension"], json::parse("[[2,4],[3,8],[4,6]]"));
  EXPECT_EQ(summary["stages"].size(), 3u);
  EXPECT_EQ(summary["stages"][2]["name"], "refinement");
  EXPECT_FALSE(summary["stages"][2].contains("peak_rss_mb"));
  EXPECT_EQ(summary["reprojection_error_per_iteration"], json::parse("[1.5,0.9,0.7]"));
  EXPECT_EQ(summary["reprojection_error"], json::parse(R"([
      {"stage": "initial", "mean_px": 0.2, "observations": 1000, "observations_added": null},
      {"stage": "extended", "mean_px": 0.6, "observations": 3100, "observations_added": 2100},
      {"stage": "refined-1", "mean_px": null, "observations": 3000, "observations_added": null,
       "same_observations": {"count": 2990, "before_px": 0.61, "after_px": 0.42}}])"));
  EXPECT_EQ(summary["options"]["seed"], 7);
  EXPECT_EQ(summary["num_images"], 9);
  // The keys the camera table shows; the rest stay in summary.json.
  EXPECT_EQ(summary["camera_setup"], json::parse(R"([
      {"camera_id": 1, "width": 640, "height": 480, "images": 5, "focal_px": 888.9,
       "focal_source": "exif-35mm", "exif_image": "a.jpg", "exif_make": "Canon",
       "exif_model": "Canon EOS 6D"},
      {"camera_id": 2, "width": 480, "height": 640, "images": 4, "focal_px": 768,
       "focal_source": "default"}])"));
}

TEST(Report, SubsamplesUniformlyToTheLimit) {
  const Reconstruction model = testing::MakeReportTestModel(8, 1500);
  ASSERT_GT(model.Points3D().size(), 1000u);
  ReportOptions options;
  options.max_points = 250;
  const json data = EmbeddedData(RenderReportHtml({}, model, options));
  EXPECT_EQ(data["points_total"], model.Points3D().size());
  EXPECT_EQ(data["points_shown"], 250);
  EXPECT_EQ(DecodeFloats(data["positions"]).size(), 3u * 250u);
  // The counts per image still come from the whole model.
  size_t observations = 0;
  for (const json& image : data["images"]) observations += image["observations"].get<size_t>();
  EXPECT_EQ(observations, model.NumObservations());
}

TEST(Report, ToleratesMissingSummaryAndKeys) {
  const auto dir = testing::MakeScratchDir();
  const Reconstruction model = testing::MakeReportTestModel(4, 50);
  // No summary at all.
  json data = EmbeddedData(RenderReportHtml({}, model, {}));
  EXPECT_TRUE(data["summary"].empty());
  EXPECT_FALSE(data["stats"]["track_length_histogram"].empty());
  // A summary with only some keys, nulls and unknown keys.
  data = EmbeddedData(RenderReportHtml(
      WriteSummary(dir, R"({"points": 12, "stages": null, "future_key": [1, 2]})"), model, {}));
  EXPECT_EQ(data["summary"], json::parse(R"({"points": 12})"));
  // An empty model.
  data = EmbeddedData(RenderReportHtml({}, Reconstruction(), {}));
  EXPECT_EQ(data["points_total"], 0);
  EXPECT_TRUE(data["images"].empty());
}

void ExpectErrorContaining(const std::function<void()>& fn, const std::string& part) {
  try {
    fn();
    ADD_FAILURE() << "no error, expected one containing '" << part << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
  }
}

TEST(Report, RejectsBadSummaryNamingFileAndKey) {
  const auto dir = testing::MakeScratchDir();
  const Reconstruction model = testing::MakeReportTestModel(4, 50);
  const auto out = dir / "report.html";
  ExpectErrorContaining([&] { WriteReport(dir / "missing.json", model, out); }, "missing.json");
  const auto bad = [&](const std::string& text, const std::string& part) {
    const auto path = WriteSummary(dir, text);
    ExpectErrorContaining([&] { WriteReport(path, model, out); }, part);
    ExpectErrorContaining([&] { WriteReport(path, model, out); }, path.string());
  };
  bad("{\"points\": ", "not valid JSON");
  bad("{\"points\": 1e999}", "not valid JSON");  // Overflow: out_of_range, not parse_error.
  bad("[1, 2]", "JSON object");
  bad(R"({"stages": 3})", "'stages'");
  bad(R"({"stages": [{"name": "a", "wall_seconds": "long"}]})", "'stages[0].wall_seconds'");
  bad(R"({"points": "many"})", "'points'");
  bad(R"({"track_length_histogram_after_extension": {"two": 3}})",
      "track_length_histogram_after_extension.two");
  bad(R"({"reprojection_error_per_iteration": ["x"]})", "'reprojection_error_per_iteration'");
  bad(R"({"reprojection_error": [{"mean_px": 1}]})", "'reprojection_error[0].stage'");
  bad(R"({"reprojection_error": [{"stage": "a", "same_observations": {"count": "all"}}]})",
      "'reprojection_error[0].same_observations.count'");
  bad(R"({"camera_setup": {"camera_id": 1}})", "'camera_setup'");
  bad(R"({"camera_setup": [{"camera_id": 1, "focal_source": 3}]})",
      "'camera_setup[0].focal_source'");
  bad(R"({"camera_setup": [{"focal_px": "long"}]})", "'camera_setup[0].focal_px'");
  // Nothing was written by the failed calls.
  EXPECT_FALSE(std::filesystem::exists(out));
  ReportOptions options;
  options.max_points = 0;
  EXPECT_THROW(WriteReport({}, model, out, options), Error);
  // A folder that does not exist: an error, no partial file.
  EXPECT_THROW(WriteReport({}, model, dir / "no" / "such" / "report.html"), Error);
}

TEST(Report, NamesCannotBreakOutOfTheDataScript) {
  Reconstruction model = testing::MakeReportTestModel(4, 50);
  model.GetImage(1).name = "</script><script>alert(1)</script>\xff.jpg";
  const std::string html = RenderReportHtml({}, model, {});
  EXPECT_EQ(html.find("<script>alert(1)"), std::string::npos);
  const json data = EmbeddedData(html);
  EXPECT_EQ(data["images"][0]["name"].get<std::string>().substr(0, 9), "</script>");
}

}  // namespace
}  // namespace densesfm
