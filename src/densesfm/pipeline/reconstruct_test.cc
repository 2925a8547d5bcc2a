#include "densesfm/pipeline/reconstruct.h"

#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "densesfm/io/colmap_model.h"
#include "densesfm/synth/synthetic_scene.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

namespace fs = std::filesystem;

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(Reconstruct, PeakRssIsMeasured) {
  EXPECT_GT(PeakRssMegabytes(), 1.0);
  if (ResetPeakRss()) {
    EXPECT_GT(PeakRssMegabytes(), 0.0);
  }
}

TEST(Reconstruct, OutputFolderRules) {
  const fs::path dir = testing::MakeScratchDir();
  // New and empty folders are fine; a marker makes them a densesfm output.
  EXPECT_FALSE(PrepareOutputFolder(dir / "new", false, false));
  EXPECT_TRUE(fs::exists(dir / "new" / ".densesfm"));
  // A previous output needs --resume or --overwrite.
  EXPECT_TRUE(Contains(ErrorOf([&] { PrepareOutputFolder(dir / "new", false, false); }),
                       "previous densesfm reconstruction; pass --resume"));
  EXPECT_TRUE(PrepareOutputFolder(dir / "new", true, false));
  CreateDirectories(dir / "new" / "stages" / "matches");
  EXPECT_FALSE(PrepareOutputFolder(dir / "new", false, true));
  EXPECT_FALSE(fs::exists(dir / "new" / "stages"));
  // Unrelated files: refused, and --overwrite keeps them.
  CreateDirectories(dir / "mine");
  WriteFileAtomically(dir / "mine" / "thesis.tex", "x");
  const std::string message = ErrorOf([&] { PrepareOutputFolder(dir / "mine", true, false); });
  EXPECT_TRUE(Contains(message, "is not a densesfm output (it holds 'thesis.tex')")) << message;
  EXPECT_FALSE(fs::exists(dir / "mine" / ".densesfm"));
  EXPECT_FALSE(PrepareOutputFolder(dir / "mine", false, true));
  EXPECT_TRUE(fs::exists(dir / "mine" / "thesis.tex"));
  WriteFileAtomically(dir / "file", "x");
  EXPECT_TRUE(
      Contains(ErrorOf([&] { PrepareOutputFolder(dir / "file", false, false); }), "not a folder"));
}

// Stores `image` as a JPEG whose EXIF orientation 6 ("rotate 90 degrees
// clockwise to display") restores it: the pixels are stored rotated back.
void WriteExifRotatedJpeg(const cv::Mat& image, const fs::path& path) {
  cv::Mat stored;
  cv::rotate(image, stored, cv::ROTATE_90_COUNTERCLOCKWISE);
  std::vector<uchar> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", stored, jpeg, {cv::IMWRITE_JPEG_QUALITY, 98}));
  // APP1 "Exif": little-endian TIFF, one IFD entry Orientation (0x0112) = 6.
  const std::vector<uchar> payload = {'E', 'x', 'i', 'f', 0, 0,    'I',  'I', 42, 0, 8,
                                      0,   0,   0,   1,   0, 0x12, 0x01, 3,   0,  1, 0,
                                      0,   0,   6,   0,   0, 0,    0,    0,   0,  0};
  const size_t length = payload.size() + 2;
  std::vector<uchar> app1 = {0xFF, 0xE1, static_cast<uchar>(length >> 8),
                             static_cast<uchar>(length & 0xFF)};
  app1.insert(app1.end(), payload.begin(), payload.end());
  jpeg.insert(jpeg.begin() + 2, app1.begin(), app1.end());
  WriteFileAtomically(path, std::string(jpeg.begin(), jpeg.end()));
}

// A tiny synthetic scene with known poses and awkward but valid input: an
// EXIF-rotated JPEG, a non-ASCII name, and files that must be skipped with a
// warning (not an image, corrupt, duplicate). Returns the known poses, whose
// image names follow the renamed files.
Reconstruction WriteAwkwardKnownPoseScene(const fs::path& dir) {
  SyntheticSceneOptions so;
  so.num_images = 5;
  so.orbit_arc_degrees = 40;
  so.supersampling = 1;
  so.num_gt_points = 0;
  so.seed = 3;
  const SyntheticScene scene = GenerateSyntheticScene(so);
  scene.Write(dir / "scene");
  const fs::path images = dir / "scene" / "images";
  Reconstruction known = ReadColmapModel(dir / "scene" / "sparse");
  for (const auto& [id, image] : known.Images()) {
    Image& mutable_image = known.GetImage(id);
    if (image.name == "view_001.png") {
      WriteExifRotatedJpeg(cv::imread((images / image.name).string()), images / "view_001.jpg");
      fs::remove(images / image.name);
      mutable_image.name = "view_001.jpg";
    } else if (image.name == "view_002.png") {
      fs::rename(images / image.name, images / "vue_\u00e9t\u00e9_002.png");
      mutable_image.name = "vue_\u00e9t\u00e9_002.png";
    }
  }
  WriteColmapModel(known, dir / "scene" / "known", ModelFormat::kText);
  // Sorted after the original, so the original is kept.
  fs::copy_file(images / "view_000.png", images / "view_000_copy.png");
  WriteFileAtomically(images / "notes.txt", "not an image");
  WriteFileAtomically(images / "broken.png", "\x89PNG garbage");
  return known;
}

// Every output is in place, no temporary folder is left, and the poses are
// exactly the known ones.
void ExpectOutputsWithKnownPoses(const fs::path& out, const Reconstruction& known,
                                 const Reconstruction& model) {
  for (const char* f :
       {"sparse/points3D.bin", "sparse-txt/points3D.txt", "points.ply", "gaussians.ply",
        "summary.json", "logs/reconstruct.log", "report.html", "stages/refined-2/DONE"}) {
    EXPECT_TRUE(fs::exists(out / f)) << f;
  }
  for (const auto& entry : fs::directory_iterator(out / "stages")) {
    EXPECT_EQ(entry.path().string().find(".tmp"), std::string::npos) << entry.path();
    EXPECT_EQ(entry.path().string().find(".work"), std::string::npos) << entry.path();
  }
  ASSERT_EQ(model.Images().size(), 5u);
  for (const auto& [id, image] : model.Images()) {
    const Image& gt = *known.FindImageWithName(image.name);
    EXPECT_LT((image.cam_from_world.rotation.coeffs() - gt.cam_from_world.rotation.coeffs()).norm(),
              1e-12);
    EXPECT_LT((image.cam_from_world.translation - gt.cam_from_world.translation).norm(), 1e-12);
    EXPECT_GT(image.NumPoints3D(), 100u) << image.name;
  }
  EXPECT_GT(model.Points3D().size(), 500u);
  EXPECT_LT(model.ComputeMeanReprojectionError(), 1.0);
}

// summary.json: each stage's name, time and memory, what extension added, and
// the errors by stage (refinement judged on the observations it kept).
void ExpectStageSummary(const nlohmann::json& s, const Reconstruction& model) {
  ASSERT_EQ(s.at("stages").size(), 5u);
  const char* names[] = {"matches", "initial", "extended", "refined-1", "refined-2"};
  for (size_t i = 0; i < 5; ++i) {
    EXPECT_EQ(s["stages"][i]["name"], names[i]);
    EXPECT_FALSE(s["stages"][i]["resumed"].get<bool>());
    EXPECT_GT(s["stages"][i]["peak_rss_mb"].get<double>(), 0.0);
    // Busy stages; the CPU time of two threads may exceed the wall time.
    EXPECT_GT(s["stages"][i]["cpu_seconds"].get<double>(), 0.0);
    EXPECT_LT(s["stages"][i]["cpu_seconds"].get<double>(),
              4.0 * s["stages"][i]["wall_seconds"].get<double>() + 1.0);
  }
  const nlohmann::json& ext = s["stages"][2]["stats"];
  EXPECT_GT(ext["observations_added"].get<size_t>(), 0u);
  EXPECT_GT(ext["mean_track_length_after"].get<double>(),
            ext["mean_track_length_before"].get<double>());
  const nlohmann::json& errors = s["reprojection_error"];
  ASSERT_EQ(errors.size(), 4u);
  EXPECT_EQ(errors[1]["stage"], "extended");
  EXPECT_EQ(errors[1]["observations_added"], ext["observations_added"]);
  EXPECT_EQ(errors[1]["observations"].get<size_t>(),
            errors[0]["observations"].get<size_t>() + ext["observations_added"].get<size_t>());
  for (size_t i : {2, 3}) {
    const nlohmann::json& same = errors[i]["same_observations"];
    EXPECT_GT(same["count"].get<size_t>(), 0u) << i;
    EXPECT_LE(same["count"].get<size_t>(), errors[i]["observations"].get<size_t>()) << i;
    EXPECT_LE(same["count"].get<size_t>(), errors[i - 1]["observations"].get<size_t>()) << i;
    EXPECT_GT(same["before_px"].get<double>(), 0.0) << i;
  }
  EXPECT_EQ(errors[3]["observations"].get<size_t>(), model.NumObservations());
  EXPECT_EQ(s["model"]["points"].get<size_t>(), model.Points3D().size());
  EXPECT_EQ(s["options"]["gaussians"]["num_iterations"], 40);
  EXPECT_EQ(s["input"]["images"], 5);
  EXPECT_EQ(s["input"]["warnings"].size(), 3u);
}

// A finished run resumes without recomputing, a lost last stage is recomputed
// bit for bit, and resuming with other options or a changed photo is refused.
void ExpectResumeRules(ReconstructOptions options) {
  const fs::path out = options.output_dir;
  const std::string bytes = ReadFileToString(out / "sparse" / "points3D.bin");
  options.resume = true;
  const ReconstructResult again = RunReconstruct(options);
  for (const auto& stage : again.summary["stages"]) EXPECT_TRUE(stage["resumed"].get<bool>());
  EXPECT_EQ(ReadFileToString(out / "sparse" / "points3D.bin"), bytes);
  fs::remove_all(out / "stages" / "refined-2");
  const ReconstructResult redo = RunReconstruct(options);
  EXPECT_FALSE(redo.summary["stages"][4]["resumed"].get<bool>());
  EXPECT_EQ(ReadFileToString(out / "sparse" / "points3D.bin"), bytes);
  options.config.gaussians.num_iterations = 41;
  std::string message = ErrorOf([&] { RunReconstruct(options); });
  EXPECT_TRUE(Contains(message, "cannot resume: option 'gaussians.num_iterations' differs"))
      << message;
  options.config.gaussians.num_iterations = 40;
  const fs::path photo = options.image_dir / "view_003.png";
  cv::Mat pixels = cv::imread(photo.string());
  pixels.at<cv::Vec3b>(0, 0)[0] ^= 1;
  ASSERT_TRUE(cv::imwrite(photo.string(), pixels));
  message = ErrorOf([&] { RunReconstruct(options); });
  EXPECT_TRUE(Contains(message, "cannot resume: image 'view_003.png' changed since that run"))
      << message;
}

// Known poses on a tiny synthetic scene: every stage runs, poses stay exact,
// extension lengthens tracks, and a resumed run reproduces the same bytes.
TEST(Reconstruct, KnownPosesEndToEndAndResume) {
  const fs::path dir = testing::MakeScratchDir();
  const Reconstruction known = WriteAwkwardKnownPoseScene(dir);
  // The EXIF-rotated JPEG reads back upright.
  ASSERT_EQ(static_cast<uint64_t>(cv::imread((dir / "scene/images/view_001.jpg").string()).cols),
            known.Cameras().begin()->second.width);
  ReconstructOptions options;
  options.image_dir = dir / "scene" / "images";
  options.output_dir = dir / "out";
  options.known_poses = dir / "scene" / "known";
  options.version = "test";
  PipelineConfig& c = options.config;
  c.num_threads = 2;
  c.seed = 5;
  c.gaussians.num_iterations = 40;
  c.gaussians.densify_from = 20;
  c.gaussians.densify_interval = 20;
  c.gaussians.densify_until = 40;
  c.gaussians.position_lr_max_steps = 40;
  const ReconstructResult result = RunReconstruct(options);
  const Reconstruction model = ReadColmapModel(options.output_dir / "sparse");
  ExpectOutputsWithKnownPoses(options.output_dir, known, model);
  ExpectStageSummary(result.summary, model);
  ExpectResumeRules(options);
}

}  // namespace
}  // namespace densesfm
