#include "densesfm/pipeline/photometric_check.h"

#include <cmath>
#include <vector>

#include <opencv2/imgproc.hpp>

namespace densesfm {

PhotometricScore ScorePosePhotometrically(const Reconstruction& model, const Camera& camera,
                                          const Rigid3d& cam_from_world, const cv::Mat& bgr,
                                          double scale) {
  constexpr int kCell = 4, kShift = 16;
  constexpr size_t kMinCells = 100;
  cv::Mat grey;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  grey.convertTo(grey, CV_32F);
  // About the pixel error of a pose from a few inliers.
  cv::GaussianBlur(grey, grey, cv::Size(0, 0), 2.0);
  const int cols = (grey.cols + kCell - 1) / kCell, rows = (grey.rows + kCell - 1) / kCell;
  struct Cell {
    double depth = std::numeric_limits<double>::infinity();
    double point_grey = 0.0;
    int x = 0, y = 0;
  };
  std::vector<Cell> cells(static_cast<size_t>(cols) * rows);
  for (const auto& [id, point] : model.Points3D()) {
    const Eigen::Vector3d in_cam = cam_from_world * point.xyz;
    if (in_cam.z() <= 0.0) continue;
    const Eigen::Vector2d xy = camera.ImgFromCam(in_cam.hnormalized()) / scale;
    const int x = static_cast<int>(std::floor(xy.x())), y = static_cast<int>(std::floor(xy.y()));
    if (x < 0 || y < 0 || x >= grey.cols || y >= grey.rows) continue;
    Cell& cell = cells[static_cast<size_t>(y / kCell) * cols + x / kCell];
    if (in_cam.z() >= cell.depth) continue;
    cell = {in_cam.z(), (point.color[0] + point.color[1] + point.color[2]) / 3.0, x, y};
  }
  std::erase_if(cells, [](const Cell& c) { return !std::isfinite(c.depth); });
  PhotometricScore score;
  if (cells.size() < kMinCells) return score;
  auto correlation = [&](int dx, int dy) {
    double n = 0, sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
    for (const Cell& c : cells) {
      const int x = c.x + dx, y = c.y + dy;
      if (x < 0 || y < 0 || x >= grey.cols || y >= grey.rows) continue;
      const double b = grey.at<float>(y, x);
      n += 1;
      sa += c.point_grey;
      sb += b;
      saa += c.point_grey * c.point_grey;
      sbb += b * b;
      sab += c.point_grey * b;
    }
    if (n < 2) return 0.0;
    const double cov = sab / n - sa / n * sb / n;
    const double va = saa / n - sa / n * sa / n, vb = sbb / n - sb / n * sb / n;
    return va > 0.0 && vb > 0.0 ? cov / std::sqrt(va * vb) : 0.0;
  };
  score.correlation = correlation(0, 0);
  double shifted = 0.0;
  int num_shifts = 0;
  for (int dy = -kShift; dy <= kShift; dy += kShift) {
    for (int dx = -kShift; dx <= kShift; dx += kShift) {
      if (dx == 0 && dy == 0) continue;
      shifted += correlation(dx, dy);
      ++num_shifts;
    }
  }
  score.contrast = score.correlation - shifted / num_shifts;
  return score;
}

}  // namespace densesfm
