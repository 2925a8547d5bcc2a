// Timing of the splatting stage on a synthetic scene: ~100k Gaussians (50k
// fixed SfM + 50k trainable) at 608x416 (0.25 MP). Not a unit test; run
//   splatting_bench [iterations] [num_points]
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>

#include "densesfm/splatting/track_extension.h"
#include "densesfm/splatting/trainer.h"
#include "densesfm/synth/synthetic_scene.h"

int main(int argc, char** argv) {
  using namespace densesfm;
  const int iterations = argc > 1 ? std::atoi(argv[1]) : 30;
  const int num_points = argc > 2 ? std::atoi(argv[2]) : 60000;
  SyntheticSceneOptions so;
  so.num_images = 6;
  so.width = 608;
  so.height = 416;
  so.focal_length = 520.0;
  so.num_gt_points = num_points;
  so.supersampling = 1;
  const SyntheticScene scene = GenerateSyntheticScene(so);
  Reconstruction model = scene.model();
  const PointCloud& gt = scene.gt_points();
  for (size_t i = 0; i < gt.points.size(); ++i) {
    std::vector<TrackElement> track;
    for (const auto& [image_id, image] : model.Images()) {
      if (track.size() == 2) break;
      if (!scene.IsVisible(image_id, gt.points[i])) continue;
      Eigen::Vector2d xy;
      model.CameraOf(image).ProjectPoint(image.cam_from_world * gt.points[i], &xy);
      Image& im = model.GetImage(image_id);
      Point2D p2;
      p2.xy = xy;
      im.points2D.push_back(p2);
      track.push_back({image_id, static_cast<point2D_t>(im.points2D.size() - 1)});
    }
    if (track.size() == 2) model.AddPoint3D(gt.points[i], track, gt.colors[i]);
  }
  std::vector<TrainingImage> images;
  for (const SyntheticView& v : scene.views()) images.push_back({v.image_id, v.image});
  GaussianTrainerOptions o;
  o.resolution_scale = 1.0;
  o.num_iterations = iterations;
  o.max_sh_degree = 1;
  o.sh_degree_interval = 1;  // Time the degree-1 path.
  GaussianTrainer trainer(model, images, o);
  std::printf("%zu Gaussians (%zu fixed), %dx%d, AVX2 %s\n", trainer.gaussians().size(),
              trainer.gaussians().num_fixed, so.width, so.height,
              RasterizerHasAvx2() ? "yes" : "no");
  trainer.Step(1);  // Warm-up.
  const TrainingTimings warm = trainer.timings();
  // CPU time as well: on a shared machine wall time mostly measures the load.
  auto cpu_ms = [] {
    timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
  };
  const double cpu0 = cpu_ms();
  const auto t0 = std::chrono::steady_clock::now();
  for (int it = 2; it <= iterations; ++it) trainer.Step(it);
  const double total =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  const double cpu_total = cpu_ms() - cpu0;
  const TrainingTimings& t = trainer.timings();
  const double n = t.iterations - warm.iterations;
  std::printf("per iteration: %.1f ms CPU (all threads)\n", cpu_total / (iterations - 1));
  std::printf("per iteration ms: total %.1f forward %.1f backward %.1f loss %.1f adam %.1f\n",
              total / n, (t.forward - warm.forward) / n, (t.backward - warm.backward) / n,
              (t.loss - warm.loss) / n, (t.adam - warm.adam) / n);
  const double cpu1 = cpu_ms();
  const TrackExtensionReport report =
      ExtendTracks(trainer.gaussians(), trainer.sfm_info(), TrackExtensionOptions{}, &model);
  std::printf("visibility %.1f ms per view (%.1f ms CPU), %zu observations added\n",
              report.visibility_ms_per_view, (cpu_ms() - cpu1) / model.Images().size(),
              report.observations_added);
  return 0;
}
