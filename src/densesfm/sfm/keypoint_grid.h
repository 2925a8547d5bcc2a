#pragma once
// The keypoints of one image that observe a 3D point, hashed on a grid of a
// search radius, so a radius query reads nine cells. Used to link 2D
// positions to a model (re-registration, the sparse rescue).

#include <cmath>
#include <cstdint>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "densesfm/scene/image.h"

namespace densesfm {

class ObservedKeypointGrid {
 public:
  // The image must outlive the grid and keep its keypoints.
  ObservedKeypointGrid(const Image& image, double radius) : image_(&image), radius_(radius) {
    for (size_t i = 0; i < image.points2D.size(); ++i) {
      if (image.points2D[i].HasPoint3D()) cells_[Key(Cell(image.points2D[i].xy))].push_back(i);
    }
  }

  // visit(const Point2D&, squared distance) for every linked keypoint within
  // the radius of xy.
  template <typename Visit>
  void ForEachWithin(const Eigen::Vector2d& xy, Visit&& visit) const {
    const auto [cx, cy] = Cell(xy);
    for (int64_t dy = -1; dy <= 1; ++dy) {
      for (int64_t dx = -1; dx <= 1; ++dx) {
        const auto it = cells_.find(Key({cx + dx, cy + dy}));
        if (it == cells_.end()) continue;
        for (const size_t i : it->second) {
          const Point2D& p = image_->points2D[i];
          const double d2 = (p.xy - xy).squaredNorm();
          if (d2 <= radius_ * radius_) visit(p, d2);
        }
      }
    }
  }

 private:
  std::pair<int64_t, int64_t> Cell(const Eigen::Vector2d& xy) const {
    return {static_cast<int64_t>(std::floor(xy.x() / radius_)),
            static_cast<int64_t>(std::floor(xy.y() / radius_))};
  }
  static int64_t Key(std::pair<int64_t, int64_t> cell) {
    return cell.first * 1000003 + cell.second;
  }

  const Image* image_;
  double radius_;
  std::unordered_map<int64_t, std::vector<size_t>> cells_;
};

}  // namespace densesfm
