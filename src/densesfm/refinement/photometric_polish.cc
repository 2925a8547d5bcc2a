#include "densesfm/refinement/photometric_polish.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <unordered_map>
#include <vector>

#include <fmt/format.h>
#include <nanoflann.hpp>

#include "densesfm/matching/epipm.h"
#include "densesfm/util/error.h"
#include "densesfm/util/threads.h"

namespace densesfm {
namespace {

// Observations of one image that belong to a 3D point, for neighbour queries.
struct ObservedPoints {
  std::vector<Eigen::Vector2f> xy;
  std::vector<point3D_t> point_ids;
  size_t kdtree_get_point_count() const { return xy.size(); }
  float kdtree_get_pt(size_t i, size_t dim) const { return xy[i][static_cast<int>(dim)]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};
using KdTree2 = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, ObservedPoints>,
                                                    ObservedPoints, 2, size_t>;

struct PolishImage {
  SubpixelImage pixels;
  ObservedPoints observed;
  std::unique_ptr<KdTree2> tree;
};

// Position of a point's observation in an image (false if it has none there).
bool ObservationIn(const Reconstruction& model, const Point3D& point, image_t image_id,
                   Eigen::Vector2d* xy) {
  for (const TrackElement& element : point.track) {
    if (element.image_id == image_id) {
      *xy = model.GetImage(image_id).points2D.at(element.point2D_idx).xy;
      return true;
    }
  }
  return false;
}

struct QueryResult {
  image_t image_id = kInvalidImageId;
  point2D_t point2D_idx = kInvalidPoint2DIdx;
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();
};

}  // namespace

void PhotometricPolishOptions::Check() const {
  alignment.Check();
  DENSESFM_CHECK_OPTION("photometric polish", max_image_size >= 0);
  DENSESFM_CHECK_OPTION("photometric polish", max_shift_px > 0.0);
  DENSESFM_CHECK_OPTION("photometric polish", num_neighbours >= 3);
  DENSESFM_CHECK_OPTION("photometric polish", min_neighbours >= 3 && min_neighbours <= num_neighbours);
  DENSESFM_CHECK_OPTION("photometric polish", neighbour_radius_px > 0.0);
  DENSESFM_CHECK_OPTION("photometric polish", max_affine_residual_px > 0.0);
}

std::string PhotometricPolishStats::Report() const {
  return fmt::format(
      "photometric polish: {} of {} queries aligned (mean shift {:.3f} px); kept: {} without a "
      "local affine map, {} left the window, {} aperture, {} low correlation; {:.2f} s",
      num_aligned, num_queries, mean_shift_px, num_no_affine, num_left_window, num_aperture,
      num_low_zncc, seconds);
}

PhotometricPolishStats PolishTracks(const PhotometricPolishOptions& options,
                                    const ImageLoader& loader, Reconstruction* reconstruction) {
  options.Check();
  if (reconstruction == nullptr) ThrowError("photometric polish: no reconstruction given");
  const auto start = std::chrono::steady_clock::now();
  const Reconstruction& model = *reconstruction;
  const int num_threads = ResolveThreadCount(options.num_threads);

  // Images at the alignment resolution, with their observed points.
  std::unordered_map<image_t, PolishImage> images;
  for (const auto& [image_id, image] : model.Images()) {
    PolishImage& entry = images[image_id];
    for (const Point2D& p : image.points2D) {
      if (p.point3D_id == kInvalidPoint3DId) continue;
      entry.observed.xy.push_back(p.xy.cast<float>());
      entry.observed.point_ids.push_back(p.point3D_id);
    }
  }
  std::vector<image_t> image_ids;
  for (const auto& [image_id, entry] : images) {
    if (!entry.observed.xy.empty()) image_ids.push_back(image_id);
  }
  std::sort(image_ids.begin(), image_ids.end());
  ForEachLoadedImage(
      loader, model, image_ids, num_threads, "photometric polish",
      [&](size_t, const Image& image, const cv::Mat& pixels) {
        const cv::Size original(pixels.cols, pixels.rows);
        PolishImage& entry = images.at(image.image_id);
        entry.pixels = MakeSubpixelImage(
            options.max_image_size > 0 ? ResizeForMatching(pixels, options.max_image_size) : pixels,
            original);
        entry.tree = std::make_unique<KdTree2>(2, entry.observed,
                                               nanoflann::KDTreeSingleIndexAdaptorParams(16));
      });

  std::vector<point3D_t> point_ids;
  for (const auto& [point_id, point] : model.Points3D()) {
    if (point.track.size() >= 2) point_ids.push_back(point_id);
  }
  std::sort(point_ids.begin(), point_ids.end());

  PhotometricPolishStats stats;
  double shift_sum = 0.0;
  std::vector<std::vector<QueryResult>> moved(point_ids.size());
  std::vector<PatchAligner> aligners(static_cast<size_t>(num_threads),
                                     PatchAligner(options.alignment));
  const size_t want = static_cast<size_t>(options.num_neighbours) + 1;  // Itself too.
#pragma omp parallel num_threads(num_threads) reduction(+ : shift_sum)
  {
    PatchAligner& aligner = aligners[static_cast<size_t>(omp_get_thread_num())];
    PhotometricPolishStats local;
    std::vector<size_t> idx(want);
    std::vector<float> d2(want);
    std::vector<Eigen::Vector2d> src, dst;
#pragma omp for schedule(dynamic, 256)
    for (size_t t = 0; t < point_ids.size(); ++t) {
      const point3D_t point_id = point_ids[t];
      const Point3D& point = model.GetPoint3D(point_id);
      const TrackElement& reference = point.track[SelectReferenceElement(model, point)];
      const PolishImage& ref = images.at(reference.image_id);
      const Eigen::Vector2d ref_xy =
          model.GetImage(reference.image_id).points2D.at(reference.point2D_idx).xy;
      const Eigen::Vector2f ref_query = ref_xy.cast<float>();
      const size_t found = ref.tree->knnSearch(ref_query.data(), want, idx.data(), d2.data());
      // Radius in reference image px.
      const double radius = options.neighbour_radius_px / ref.pixels.scale_x;
      for (const TrackElement& element : point.track) {
        if (element.image_id == reference.image_id) continue;
        ++local.num_queries;
        const PolishImage& query = images.at(element.image_id);
        src.clear();
        dst.clear();
        for (size_t n = 0; n < found; ++n) {
          if (d2[n] > radius * radius) break;
          const point3D_t other_id = ref.observed.point_ids[idx[n]];
          if (other_id == point_id) continue;
          Eigen::Vector2d other_xy;
          if (!ObservationIn(model, model.GetPoint3D(other_id), element.image_id, &other_xy)) {
            continue;
          }
          src.push_back(ref.observed.xy[idx[n]].cast<double>());
          dst.push_back(other_xy);
        }
        Eigen::Matrix2d affine;
        double rms = 0.0;  // Query image px.
        const bool ok = static_cast<int>(src.size()) >= options.min_neighbours &&
                        FitLocalAffine(src, dst, &affine, &rms) &&
                        rms * query.pixels.scale_x <= options.max_affine_residual_px;
        if (!ok) {
          ++local.num_no_affine;
          continue;
        }
        const Eigen::Vector2d query_xy =
            model.GetImage(element.image_id).points2D.at(element.point2D_idx).xy;
        const Eigen::Matrix2d to_dst =
            Eigen::Vector2d(query.pixels.scale_x, query.pixels.scale_y).asDiagonal();
        const Eigen::Matrix2d from_src =
            Eigen::Vector2d(1.0 / ref.pixels.scale_x, 1.0 / ref.pixels.scale_y).asDiagonal();
        const Eigen::Matrix2f L = (to_dst * affine * from_src).cast<float>();
        const Eigen::Vector2f s(static_cast<float>(ref_xy.x() * ref.pixels.scale_x - 0.5),
                                static_cast<float>(ref_xy.y() * ref.pixels.scale_y - 0.5));
        const Eigen::Vector2f d(static_cast<float>(query_xy.x() * query.pixels.scale_x - 0.5),
                                static_cast<float>(query_xy.y() * query.pixels.scale_y - 0.5));
        Eigen::Vector2f aligned;
        using Outcome = PatchAligner::Outcome;
        const Outcome outcome =
            aligner.Align(ref.pixels, query.pixels, s, d, L, options.max_shift_px, &aligned);
        if (outcome == Outcome::kAligned) {
          const Eigen::Vector2d xy((aligned.x() + 0.5) / query.pixels.scale_x,
                                   (aligned.y() + 0.5) / query.pixels.scale_y);
          moved[t].push_back({element.image_id, element.point2D_idx, xy});
          shift_sum += (xy - query_xy).norm();
          ++local.num_aligned;
        } else if (outcome == Outcome::kLeftWindow) {
          ++local.num_left_window;
        } else if (outcome == Outcome::kAperture) {
          ++local.num_aperture;
        } else {
          ++local.num_low_zncc;
        }
      }
    }
#pragma omp critical(densesfm_polish_stats)
    {
      stats.num_queries += local.num_queries;
      stats.num_aligned += local.num_aligned;
      stats.num_no_affine += local.num_no_affine;
      stats.num_left_window += local.num_left_window;
      stats.num_aperture += local.num_aperture;
      stats.num_low_zncc += local.num_low_zncc;
    }
  }
  // Written back after the parallel pass: every query read the model as it was.
  for (const std::vector<QueryResult>& results : moved) {
    for (const QueryResult& r : results) {
      reconstruction->GetImage(r.image_id).points2D[r.point2D_idx].xy = r.xy;
    }
  }
  if (stats.num_aligned > 0) stats.mean_shift_px = shift_sum / static_cast<double>(stats.num_aligned);
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return stats;
}

}  // namespace densesfm
