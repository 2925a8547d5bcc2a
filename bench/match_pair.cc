// Matches image pairs with EpiPM and reports, per pair: verified matches,
// CPU and wall seconds, coverage (share of A's warp cells above the sampling
// threshold) and, with a GT model (COLMAP text, PINHOLE cameras), the share
// of matches with symmetric epipolar distance < 1.5 px under the GT F, next to
// SIFT + ratio-test (0.8, mutual) matches of the same pair. SIFT features are
// cached across pairs as in the matching driver.
//   match_pair IMAGE_DIR GT_MODEL_DIR|- THREADS NAME_A NAME_B [NAME_A NAME_B ...]
//   match_pair IMAGE_DIR GT_MODEL_DIR|- THREADS --consecutive   (all (i, i+1) pairs)

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <spdlog/spdlog.h>

#include "densesfm/matching/epipm.h"
#include "densesfm/matching/image_loader.h"
#include "densesfm/matching/match_images.h"
#include "densesfm/matching/sampling.h"
#include "densesfm/matching/sparse_geometry.h"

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

double EpipolarDistance(const Eigen::Matrix3d& F, double xa, double ya, double xb, double yb) {
  const Eigen::Vector3d a(xa, ya, 1), b(xb, yb, 1);
  const Eigen::Vector3d la = F * a, lb = F.transpose() * b;
  const double r = std::abs(b.dot(la));
  return 0.5 * (r / la.head<2>().norm() + r / lb.head<2>().norm());
}

double CpuSeconds() { return static_cast<double>(std::clock()) / CLOCKS_PER_SEC; }

}  // namespace

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr,
                 "usage: %s IMAGE_DIR GT_MODEL_DIR|- THREADS (NAME_A NAME_B ...|--consecutive)\n",
                 argv[0]);
    return 2;
  }
  const std::string dir = argv[1], gt_dir = argv[2];
  densesfm::MatchingOptions options;
  options.num_threads = std::stoi(argv[3]);
  // Option overrides for experiments: MATCH_REFIT_MAX_INLIERS, MATCH_COARSE_SEED (0/1).
  if (const char* v = std::getenv("MATCH_REFIT_MAX_INLIERS"))
    options.dense_refit_max_inliers = std::atoi(v);
  if (const char* v = std::getenv("MATCH_COARSE_SEED")) options.coarse_seed = std::atoi(v) != 0;
  std::vector<std::pair<std::string, std::string>> pairs;
  if (std::string(argv[4]) == "--consecutive") {
    const auto names = densesfm::ListImages(dir);
    for (size_t k = 0; k + 1 < names.size(); ++k) pairs.emplace_back(names[k], names[k + 1]);
  } else {
    for (int k = 4; k + 1 < argc; k += 2) pairs.emplace_back(argv[k], argv[k + 1]);
  }
  std::map<std::string, Pose> gt;
  if (gt_dir != "-") gt = ReadGt(gt_dir);
  auto cache = std::make_shared<densesfm::FeatureCache>();
  densesfm::EpiPMMatcher matcher(options, cache);
  std::map<std::string, densesfm::MatchImage> images;
  double total_cpu = 0, total_wall = 0, total_precision = 0, total_sift_precision = 0;
  size_t total_matches = 0, total_sift = 0;
  int ok_pairs = 0;
  for (const auto& [name_a, name_b] : pairs) {
    for (const std::string& name : {name_a, name_b}) {
      if (images.count(name)) continue;
      auto image = densesfm::LoadMatchImage(dir, name, options.max_image_size);
      if (!image) return 1;
      images[name] = *image;
    }
    const densesfm::MatchImage& a = images[name_a];
    const densesfm::MatchImage& b = images[name_b];
    // Features once per image (as the driver's cache), not charged to the pair.
    const cv::Mat ma = densesfm::ResizeForMatching(a.image, options.max_image_size);
    const cv::Mat mb = densesfm::ResizeForMatching(b.image, options.max_image_size);
    const auto fa = cache->Get(a.name, ma, options);
    const auto fb = cache->Get(b.name, mb, options);
    const double cpu0 = CpuSeconds();
    const auto start = std::chrono::steady_clock::now();
    const densesfm::DenseWarp warp = matcher.Match(a, b);
    const auto matches = densesfm::SampleMatches(
        warp, densesfm::MakeSamplingOptions(options, warp, matcher.SampleThreshold()));
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const double cpu = CpuSeconds() - cpu0;
    double coverage = 0;
    if (warp.ok()) {
      coverage = static_cast<double>(cv::countNonZero(warp.cert_ab >= matcher.SampleThreshold())) /
                 warp.cert_ab.total();
    }
    const int sift_inliers = densesfm::EstimateTwoViewGeometry(*fa, *fb, options).num_inliers;
    // SIFT + ratio test baseline, in original pixels.
    const auto sift = densesfm::MatchSiftFeatures(*fa, *fb, 0.8);
    const double sa = static_cast<double>(a.OriginalSize().width) / ma.cols;
    const double sb = static_cast<double>(b.OriginalSize().width) / mb.cols;
    double precision = -1, sift_precision = -1;
    if (gt.count(name_a) && gt.count(name_b)) {
      const Pose& pa = gt.at(name_a);
      const Pose& pb = gt.at(name_b);
      // x_b^T F x_a = 0 in COLMAP pixels, from the relative pose b_from_a.
      const Eigen::Matrix3d R = pb.R * pa.R.transpose();
      const Eigen::Vector3d t = pb.t - R * pa.t;
      const Eigen::Matrix3d F = pb.K.inverse().transpose() * Skew(t) * R * pa.K.inverse();
      size_t good = 0, sift_good = 0;
      for (const auto& m : matches) good += EpipolarDistance(F, m.xa, m.ya, m.xb, m.yb) < 1.5;
      for (const auto& [i, j] : sift) {
        sift_good += EpipolarDistance(F, fa->xy[i].x() * sa, fa->xy[i].y() * sa, fb->xy[j].x() * sb,
                                      fb->xy[j].y() * sb) < 1.5;
      }
      precision = matches.empty() ? 0 : static_cast<double>(good) / matches.size();
      sift_precision = sift.empty() ? 0 : static_cast<double>(sift_good) / sift.size();
    }
    std::printf(
        "%s %s: %s, %zu verified (%.1f%% < 1.5 px), %d SIFT F inliers, SIFT+ratio %zu (%.1f%%), "
        "coverage %.1f%%, %.2f CPU s, %.2f wall s (%d threads, grid %dx%d)\n",
        name_a.c_str(), name_b.c_str(), warp.ok() ? "ok" : warp.failure.c_str(), matches.size(),
        100 * precision, sift_inliers, sift.size(), 100 * sift_precision, 100 * coverage, cpu, wall,
        options.num_threads, warp.grid_a.width, warp.grid_a.height);
    std::fflush(stdout);
    total_cpu += cpu;
    total_wall += wall;
    if (warp.ok()) {
      ++ok_pairs;
      total_matches += matches.size();
      total_sift += sift.size();
      total_precision += precision * matches.size();
      total_sift_precision += sift_precision * sift.size();
    }
  }
  std::printf(
      "SUMMARY %zu pairs, %d ok: mean %.0f verified (%.1f%% < 1.5 px), mean SIFT+ratio "
      "%.0f (%.1f%%), %.2f CPU s and %.2f wall s per pair\n",
      pairs.size(), ok_pairs, ok_pairs ? double(total_matches) / ok_pairs : 0.0,
      total_matches ? 100 * total_precision / total_matches : 0.0,
      ok_pairs ? double(total_sift) / ok_pairs : 0.0,
      total_sift ? 100 * total_sift_precision / total_sift : 0.0, total_cpu / pairs.size(),
      total_wall / pairs.size());
  return 0;
}
