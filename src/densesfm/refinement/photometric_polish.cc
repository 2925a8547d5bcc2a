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
using KdTree2 =
    nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, ObservedPoints>,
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
  DENSESFM_CHECK_OPTION("photometric polish",
                        min_neighbours >= 3 && min_neighbours <= num_neighbours);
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

namespace {

using PolishImages = std::unordered_map<image_t, PolishImage>;

// Images at the alignment resolution, with their observed points.
PolishImages LoadPolishImages(const PhotometricPolishOptions& options, const ImageLoader& loader,
                              const Reconstruction& model, int num_threads) {
  PolishImages images;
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
  return images;
}

// One thread's polish: aligns every query observation of a track to its
// reference under the local affine map of the neighbouring points.
class TrackPolisher {
 public:
  TrackPolisher(const PhotometricPolishOptions& options, const Reconstruction& model,
                const PolishImages& images, PatchAligner* aligner)
      : options_(options), model_(model), images_(images), aligner_(*aligner),
        want_(static_cast<size_t>(options.num_neighbours) + 1),  // Itself too.
        idx_(want_), d2_(want_) {}

  // Appends the aligned observations of the point to *moved.
  void Polish(point3D_t point_id, std::vector<QueryResult>* moved) {
    const Point3D& point = model_.GetPoint3D(point_id);
    const TrackElement& reference = point.track[SelectReferenceElement(model_, point)];
    const PolishImage& ref = images_.at(reference.image_id);
    const Eigen::Vector2d ref_xy =
        model_.GetImage(reference.image_id).points2D.at(reference.point2D_idx).xy;
    const Eigen::Vector2f ref_query = ref_xy.cast<float>();
    found_ = ref.tree->knnSearch(ref_query.data(), want_, idx_.data(), d2_.data());
    for (const TrackElement& element : point.track) {
      if (element.image_id == reference.image_id) continue;
      ++stats.num_queries;
      Eigen::Matrix2d affine;
      if (!FitNeighbourAffine(point_id, ref, element, &affine)) {
        ++stats.num_no_affine;
        continue;
      }
      AlignQuery(ref, ref_xy, element, affine, moved);
    }
  }

  PhotometricPolishStats stats;  // Counts only.
  double shift_sum = 0.0;

 private:
  // The affine map from reference to query px fitted to the neighbours found
  // around the reference observation that the query image also observes.
  bool FitNeighbourAffine(point3D_t point_id, const PolishImage& ref, const TrackElement& element,
                          Eigen::Matrix2d* affine) {
    // Radius in reference image px.
    const double radius = options_.neighbour_radius_px / ref.pixels.scale_x;
    src_.clear();
    dst_.clear();
    for (size_t n = 0; n < found_; ++n) {
      if (d2_[n] > radius * radius) break;
      const point3D_t other_id = ref.observed.point_ids[idx_[n]];
      if (other_id == point_id) continue;
      Eigen::Vector2d other_xy;
      if (!ObservationIn(model_, model_.GetPoint3D(other_id), element.image_id, &other_xy)) {
        continue;
      }
      src_.push_back(ref.observed.xy[idx_[n]].cast<double>());
      dst_.push_back(other_xy);
    }
    double rms = 0.0;  // Query image px.
    return static_cast<int>(src_.size()) >= options_.min_neighbours &&
           FitLocalAffine(src_, dst_, affine, &rms) &&
           rms * images_.at(element.image_id).pixels.scale_x <= options_.max_affine_residual_px;
  }

  void AlignQuery(const PolishImage& ref, const Eigen::Vector2d& ref_xy,
                  const TrackElement& element, const Eigen::Matrix2d& affine,
                  std::vector<QueryResult>* moved) {
    const PolishImage& query = images_.at(element.image_id);
    const Eigen::Vector2d query_xy =
        model_.GetImage(element.image_id).points2D.at(element.point2D_idx).xy;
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
        aligner_.Align(ref.pixels, query.pixels, s, d, L, options_.max_shift_px, &aligned);
    if (outcome == Outcome::kAligned) {
      const Eigen::Vector2d xy((aligned.x() + 0.5) / query.pixels.scale_x,
                               (aligned.y() + 0.5) / query.pixels.scale_y);
      moved->push_back({element.image_id, element.point2D_idx, xy});
      shift_sum += (xy - query_xy).norm();
      ++stats.num_aligned;
    } else if (outcome == Outcome::kLeftWindow) {
      ++stats.num_left_window;
    } else if (outcome == Outcome::kAperture) {
      ++stats.num_aperture;
    } else {
      ++stats.num_low_zncc;
    }
  }

  const PhotometricPolishOptions& options_;
  const Reconstruction& model_;
  const PolishImages& images_;
  PatchAligner& aligner_;
  const size_t want_;
  std::vector<size_t> idx_;
  std::vector<float> d2_;
  size_t found_ = 0;
  std::vector<Eigen::Vector2d> src_, dst_;
};

void AddCounts(const PhotometricPolishStats& from, PhotometricPolishStats* to) {
  to->num_queries += from.num_queries;
  to->num_aligned += from.num_aligned;
  to->num_no_affine += from.num_no_affine;
  to->num_left_window += from.num_left_window;
  to->num_aperture += from.num_aperture;
  to->num_low_zncc += from.num_low_zncc;
}

}  // namespace

PhotometricPolishStats PolishTracks(const PhotometricPolishOptions& options,
                                    const ImageLoader& loader, Reconstruction* reconstruction) {
  options.Check();
  if (reconstruction == nullptr) ThrowError("photometric polish: no reconstruction given");
  const auto start = std::chrono::steady_clock::now();
  const Reconstruction& model = *reconstruction;
  const int num_threads = ResolveThreadCount(options.num_threads);
  const PolishImages images = LoadPolishImages(options, loader, model, num_threads);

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
#pragma omp parallel num_threads(num_threads) reduction(+ : shift_sum)
  {
    TrackPolisher polisher(options, model, images,
                           &aligners[static_cast<size_t>(omp_get_thread_num())]);
#pragma omp for schedule(dynamic, 256)
    for (size_t t = 0; t < point_ids.size(); ++t) polisher.Polish(point_ids[t], &moved[t]);
    shift_sum += polisher.shift_sum;
#pragma omp critical(densesfm_polish_stats)
    AddCounts(polisher.stats, &stats);
  }
  // Written back after the parallel pass: every query read the model as it was.
  for (const std::vector<QueryResult>& results : moved) {
    for (const QueryResult& r : results) {
      reconstruction->GetImage(r.image_id).points2D[r.point2D_idx].xy = r.xy;
    }
  }
  if (stats.num_aligned > 0)
    stats.mean_shift_px = shift_sum / static_cast<double>(stats.num_aligned);
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return stats;
}

}  // namespace densesfm
