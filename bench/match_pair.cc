// Matches one image pair with EpiPM and reports verified matches, time, and
// (with --gt-model, a COLMAP text model with PINHOLE cameras) the share of
// matches with symmetric epipolar distance below 1.5 px under the GT F.
//   match_pair IMAGE_DIR NAME_A NAME_B [GT_MODEL_DIR] [--threads N]

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <spdlog/spdlog.h>

#include "densesfm/matching/epipm.h"
#include "densesfm/matching/image_loader.h"
#include "densesfm/matching/sampling.h"

namespace {

struct Pose {
  Eigen::Matrix3d K, R;
  Eigen::Vector3d t;
};

// Minimal reader: PINHOLE cameras.txt and images.txt (poses only).
std::map<std::string, Pose> ReadGt(const std::string& dir) {
  std::map<int, Eigen::Matrix3d> cameras;
  std::ifstream cams(dir + "/cameras.txt");
  for (std::string line; std::getline(cams, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream in(line);
    int id, w, h;
    std::string model;
    double fx, fy, cx, cy;
    in >> id >> model >> w >> h >> fx >> fy >> cx >> cy;
    Eigen::Matrix3d K;
    K << fx, 0, cx, 0, fy, cy, 0, 0, 1;
    cameras[id] = K;
  }
  std::map<std::string, Pose> poses;
  std::ifstream imgs(dir + "/images.txt");
  for (std::string line; std::getline(imgs, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream in(line);
    int id, cam;
    double qw, qx, qy, qz, tx, ty, tz;
    std::string name;
    if (!(in >> id >> qw >> qx >> qy >> qz >> tx >> ty >> tz >> cam >> name)) continue;
    Pose p;
    p.K = cameras.at(cam);
    p.R = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
    p.t = Eigen::Vector3d(tx, ty, tz);
    poses[name] = p;
    std::getline(imgs, line);  // POINTS2D line.
  }
  return poses;
}

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: %s IMAGE_DIR NAME_A NAME_B [GT_MODEL_DIR] [THREADS]\n", argv[0]);
    return 2;
  }
  spdlog::set_level(spdlog::level::debug);
  const std::string dir = argv[1], name_a = argv[2], name_b = argv[3];
  densesfm::MatchingOptions options;
  if (argc > 5) options.num_threads = std::stoi(argv[5]);
  const auto a = densesfm::LoadMatchImage(dir, name_a, options.max_image_size);
  const auto b = densesfm::LoadMatchImage(dir, name_b, options.max_image_size);
  if (!a || !b) return 1;
  densesfm::EpiPMMatcher matcher(options);
  const auto start = std::chrono::steady_clock::now();
  const densesfm::DenseWarp warp = matcher.Match(*a, *b);
  const auto matches = densesfm::SampleMatches(
      warp, densesfm::MakeSamplingOptions(options, warp, matcher.SampleThreshold()));
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("%s %s: %s, %zu verified matches, %.2f s (%d threads, grid %dx%d)\n",
              name_a.c_str(), name_b.c_str(), warp.ok() ? "ok" : warp.failure.c_str(),
              matches.size(), seconds, options.num_threads, warp.grid_a.width,
              warp.grid_a.height);
  if (argc > 4 && !matches.empty()) {
    const auto gt = ReadGt(argv[4]);
    const Pose& pa = gt.at(name_a);
    const Pose& pb = gt.at(name_b);
    // x_b^T F x_a = 0 in COLMAP pixels, from the relative pose b_from_a.
    const Eigen::Matrix3d R = pb.R * pa.R.transpose();
    const Eigen::Vector3d t = pb.t - R * pa.t;
    const Eigen::Matrix3d F = pb.K.inverse().transpose() * Skew(t) * R * pa.K.inverse();
    size_t good = 0;
    std::vector<double> errors;
    for (const auto& m : matches) {
      const Eigen::Vector3d xa(m.xa, m.ya, 1), xb(m.xb, m.yb, 1);
      const Eigen::Vector3d la = F * xa, lb = F.transpose() * xb;
      const double r = xb.dot(la);
      const double d = 0.5 * (std::abs(r) / la.head<2>().norm() + std::abs(r) / lb.head<2>().norm());
      errors.push_back(d);
      good += d < 1.5;
    }
    std::sort(errors.begin(), errors.end());
    std::printf("symmetric epipolar distance < 1.5 px: %.1f%% (median %.2f px, original pixels)\n",
                100.0 * good / matches.size(), errors[errors.size() / 2]);
  }
  return warp.ok() ? 0 : 1;
}
