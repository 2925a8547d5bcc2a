#include "densesfm/refinement/ray_refinement.h"

#include <omp.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <unordered_map>
#include <vector>

#include <Eigen/Eigenvalues>
#include <fmt/format.h>
#include <nanoflann.hpp>
#include <opencv2/imgproc.hpp>

#include "densesfm/util/error.h"
#include "densesfm/util/threads.h"

namespace densesfm {
namespace {

// A view's intensities in [0, 1] at the refinement resolution.
struct RayImage {
  cv::Mat gray;        // CV_32F.
  double scale = 1.0;  // Map pixels per image pixel.

  // Bilinear intensity at image position xy (COLMAP convention), clamped at
  // the border.
  float Sample(const Eigen::Vector2d& xy) const {
    const double x = std::clamp(xy.x() * scale - 0.5, 0.0, gray.cols - 1.001);
    const double y = std::clamp(xy.y() * scale - 0.5, 0.0, gray.rows - 1.001);
    const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
    const auto fx = static_cast<float>(x - x0), fy = static_cast<float>(y - y0);
    const float* row0 = gray.ptr<float>(y0) + x0;
    const float* row1 = gray.ptr<float>(std::min(y0 + 1, gray.rows - 1)) + x0;
    const int dx = x0 + 1 < gray.cols ? 1 : 0;
    return (1 - fy) * ((1 - fx) * row0[0] + fx * row0[dx]) +
           fy * ((1 - fx) * row1[0] + fx * row1[dx]);
  }
};

cv::Mat ToGrayFloat(const cv::Mat& image) {
  cv::Mat gray;
  if (image.channels() == 3) {
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  } else if (image.channels() == 4) {
    cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  } else {
    gray = image;
  }
  const double unit = gray.depth() == CV_8U    ? 1.0 / 255.0
                      : gray.depth() == CV_16U ? 1.0 / 65535.0
                                               : 1.0;
  cv::Mat result;
  gray.convertTo(result, CV_32F, unit);
  return result;
}

using RayImages = std::unordered_map<image_t, RayImage>;

// The images the tracks observe.
RayImages LoadRayImages(const RayRefinementOptions& options, const ImageLoader& loader,
                        const Reconstruction& model, std::span<const point3D_t> point_ids,
                        int num_threads) {
  std::vector<image_t> image_ids;
  for (const point3D_t id : point_ids) {
    for (const TrackElement& e : model.GetPoint3D(id).track) image_ids.push_back(e.image_id);
  }
  std::sort(image_ids.begin(), image_ids.end());
  image_ids.erase(std::unique(image_ids.begin(), image_ids.end()), image_ids.end());
  RayImages images;
  for (const image_t id : image_ids) images[id];
  ForEachLoadedImage(loader, model, image_ids, num_threads, "ray refinement",
                     [&](size_t, const Image& image, const cv::Mat& pixels) {
                       RayImage& entry = images.at(image.image_id);
                       cv::Mat gray = ToGrayFloat(pixels);
                       const int longest = std::max(gray.cols, gray.rows);
                       if (options.max_image_size > 0 && longest > options.max_image_size) {
                         entry.scale = static_cast<double>(options.max_image_size) / longest;
                         cv::resize(gray, gray, cv::Size(), entry.scale, entry.scale,
                                    cv::INTER_AREA);
                       }
                       entry.gray = gray;
                     });
  return images;
}

// The model's 3-D points for nearest-neighbour queries.
struct PointCloudAdaptor {
  std::vector<Eigen::Vector3d> xyz;
  size_t kdtree_get_point_count() const { return xyz.size(); }
  double kdtree_get_pt(size_t i, size_t dim) const { return xyz[i][static_cast<int>(dim)]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};
using PointTree =
    nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, PointCloudAdaptor>,
                                        PointCloudAdaptor, 3, size_t>;

// Normal of the points around xyz (smallest principal direction), facing
// `toward`; the viewing direction when the neighbourhood is degenerate.
Eigen::Vector3d EstimateNormal(const PointTree& tree, const PointCloudAdaptor& cloud,
                               const Eigen::Vector3d& xyz, const Eigen::Vector3d& toward, size_t k,
                               std::vector<size_t>* idx, std::vector<double>* d2) {
  idx->resize(k);
  d2->resize(k);
  const size_t found = tree.knnSearch(xyz.data(), k, idx->data(), d2->data());
  const Eigen::Vector3d view = toward.normalized();
  if (found < 6) return view;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < found; ++i) mean += cloud.xyz[(*idx)[i]];
  mean /= static_cast<double>(found);
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < found; ++i) {
    const Eigen::Vector3d d = cloud.xyz[(*idx)[i]] - mean;
    covariance += d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(covariance);
  const Eigen::Vector3d values = solver.eigenvalues();
  if (!(values(1) > 0.0) || values(0) > 0.5 * values(1)) return view;  // No clear plane.
  Eigen::Vector3d normal = solver.eigenvectors().col(0);
  if (normal.dot(view) < 0.0) normal = -normal;
  // A plane seen edge-on cannot carry a patch; lean it toward the view.
  if (normal.dot(view) < 0.2) return view;
  return normal;
}

// One thread's refinement of tracks along their reference rays.
class RayTrackRefiner {
 public:
  RayTrackRefiner(const RayRefinementOptions& options, const Reconstruction& model,
                  const RayImages& images, const PointTree& tree, const PointCloudAdaptor& cloud)
      : options_(options), model_(model), images_(images), tree_(tree), cloud_(cloud) {
    const int r = options.patch_radius;
    for (int dy = -r; dy <= r; ++dy) {
      for (int dx = -r; dx <= r; ++dx) offsets_.emplace_back(dx, dy);
    }
    centre_index_ = offsets_.size() / 2;  // Offset (0, 0).
  }

  RayTrackResult Refine(point3D_t point_id) {
    const Point3D& point = model_.GetPoint3D(point_id);
    RayTrackResult result;
    result.point_id = point_id;
    result.xyz = point.xyz;
    for (const TrackElement& e : point.track) result.new_xy.push_back(XyOf(e));
    reference_ = SelectReferenceElement(model_, point);
    if (!SetUpReference(point)) {
      result.outcome = RayTrackResult::Outcome::kFlat;
      return result;
    }
    SetUpQueries(point);
    if (queries_.empty()) return result;
    SearchDepth(&result);
    if (result.outcome != RayTrackResult::Outcome::kRefined) return result;
    WriteProjections(point, &result);
    return result;
  }

 private:
  struct Query {
    size_t element = 0;
    const Camera* camera = nullptr;
    const RayImage* image = nullptr;
    Eigen::Vector3d centre;             // Reference camera centre in this camera's frame.
    std::vector<Eigen::Vector3d> dirs;  // Patch ray directions (scaled, see SetUpQueries).
  };

  Eigen::Vector2d XyOf(const TrackElement& e) const {
    return model_.GetImage(e.image_id).points2D.at(e.point2D_idx).xy;
  }

  // Reference patch intensities, rays and the tangent plane's normal; false
  // for a flat patch or a point behind the reference view.
  bool SetUpReference(const Point3D& point) {
    const TrackElement& element = point.track[reference_];
    const Image& image = model_.GetImage(element.image_id);
    const Camera& camera = model_.CameraOf(image);
    const RayImage& pixels = images_.at(element.image_id);
    const Eigen::Vector2d xy = XyOf(element);
    world_from_ref_ = image.cam_from_world.Inverse();
    centre_ = world_from_ref_.translation;
    const Eigen::Matrix3d ref_to_world = world_from_ref_.rotation.toRotationMatrix();
    const Eigen::Vector2d uv = camera.CamFromImg(xy);
    ray_ = ref_to_world * Eigen::Vector3d(uv.x(), uv.y(), 1.0);
    depth0_ = (image.cam_from_world * point.xyz).z();
    if (!(depth0_ > 0.0)) return false;
    const Eigen::Vector3d normal =
        EstimateNormal(tree_, cloud_, point.xyz, centre_ - point.xyz,
                       static_cast<size_t>(options_.num_normal_neighbours), &idx_, &d2_);
    // Patch pixel p sits on the plane through X(d) = C + d ray at
    // C + d k_p dir_p with k_p = (n . ray) / (n . dir_p): linear in d.
    const double step = 1.0 / pixels.scale;  // One refinement pixel.
    patch_.clear();
    ref_dirs_.clear();
    for (const Eigen::Vector2d& offset : offsets_) {
      const Eigen::Vector2d p = xy + step * offset;
      const Eigen::Vector2d puv = camera.CamFromImg(p);
      const Eigen::Vector3d dir = ref_to_world * Eigen::Vector3d(puv.x(), puv.y(), 1.0);
      const double along = normal.dot(dir);
      if (!(std::abs(along) > 1e-6)) return false;
      ref_dirs_.push_back(dir * (normal.dot(ray_) / along));
      patch_.push_back(pixels.Sample(p));
    }
    return Normalize(&patch_) > options_.min_patch_std;
  }

  void SetUpQueries(const Point3D& point) {
    queries_.clear();
    for (size_t k = 0; k < point.track.size(); ++k) {
      if (k == reference_) continue;
      const Image& image = model_.GetImage(point.track[k].image_id);
      Query query;
      query.element = k;
      query.camera = &model_.CameraOf(image);
      query.image = &images_.at(point.track[k].image_id);
      query.centre = image.cam_from_world * centre_;
      const Eigen::Matrix3d rotation = image.cam_from_world.rotation.toRotationMatrix();
      for (const Eigen::Vector3d& dir : ref_dirs_) query.dirs.push_back(rotation * dir);
      queries_.push_back(std::move(query));
    }
  }

  // The patch pixels' positions in the query at depth d: the centre pixel's
  // projection and the local affine map of the patch from its neighbours'
  // projections (central differences). The plane-induced warp is a
  // homography, affine to second order across a 7 px patch, so five
  // projections stand in for one per pixel. False when the patch is not in
  // front of the query's camera.
  bool ProjectPatch(const Query& query, double d, std::vector<Eigen::Vector2d>* xy) const {
    const int r = options_.patch_radius;
    const size_t width = static_cast<size_t>(2 * r + 1);
    const std::array<size_t, 5> samples = {centre_index_, centre_index_ - 1, centre_index_ + 1,
                                           centre_index_ - width, centre_index_ + width};
    std::array<Eigen::Vector2d, 5> image;
    for (size_t i = 0; i < samples.size(); ++i) {
      const Eigen::Vector3d cam = query.centre + d * query.dirs[samples[i]];
      if (!(cam.z() > 0.0) || !query.camera->ProjectPoint(cam, &image[i])) return false;
    }
    const Eigen::Vector2d along_x = 0.5 * (image[2] - image[1]);
    const Eigen::Vector2d along_y = 0.5 * (image[4] - image[3]);
    xy->clear();
    for (const Eigen::Vector2d& offset : offsets_) {
      xy->push_back(image[0] + offset.x() * along_x + offset.y() * along_y);
    }
    return true;
  }

  // Mean ZNCC over the queries at depth d; per-query values in *zncc.
  double Score(double d, std::vector<double>* zncc) {
    double sum = 0.0;
    size_t n = 0;
    if (zncc != nullptr) zncc->assign(queries_.size(), -1.0);
    for (size_t q = 0; q < queries_.size(); ++q) {
      const Query& query = queries_[q];
      if (!ProjectPatch(query, d, &projected_)) continue;
      warped_.clear();
      for (const Eigen::Vector2d& xy : projected_) warped_.push_back(query.image->Sample(xy));
      const double std = Normalize(&warped_);
      double value = 0.0;
      if (std > 1e-6) {
        for (size_t i = 0; i < patch_.size(); ++i) value += patch_[i] * warped_[i];
        value /= static_cast<double>(patch_.size());
      }
      if (zncc != nullptr) (*zncc)[q] = value;
      sum += value;
      ++n;
    }
    return n > 0 ? sum / static_cast<double>(n) : -1.0;
  }

  // Pixels per unit depth of the point's image in the view where it moves most.
  double LargestPixelRate() const {
    double rate = 0.0;
    const double h = 1e-4 * depth0_;
    for (const Query& query : queries_) {
      const Eigen::Vector3d& dir = query.dirs[centre_index_];
      Eigen::Vector2d a, b;
      if (!query.camera->ProjectPoint(query.centre + depth0_ * dir, &a) ||
          !query.camera->ProjectPoint(query.centre + (depth0_ + h) * dir, &b)) {
        continue;
      }
      rate = std::max(rate, (b - a).norm() / h);
    }
    return rate;
  }

  // Vertex of the parabola through (-1, lo), (0, mid), (1, hi), in [-0.5, 0.5].
  static double ParabolaPeak(double lo, double mid, double hi) {
    const double curvature = lo - 2.0 * mid + hi;
    if (!(curvature < 0.0)) return 0.0;
    return std::clamp(0.5 * (lo - hi) / curvature, -0.5, 0.5);
  }

  // True when a local maximum of the coarse scores at least
  // rival_separation_px from the best sample comes within min_peak_margin of
  // it: repeated texture along the ray, where the best depth is a guess.
  bool HasRivalPeak(int best, int half) const {
    if (!(options_.min_peak_margin > 0.0)) return false;
    const int separation = std::max(
        1, static_cast<int>(std::lround(options_.rival_separation_px / options_.coarse_step_px)));
    const double rival_above = scores_[static_cast<size_t>(best + half)] - options_.min_peak_margin;
    for (int i = -half + 1; i < half; ++i) {
      if (std::abs(i - best) < separation) continue;
      const size_t k = static_cast<size_t>(i + half);
      if (scores_[k] >= scores_[k - 1] && scores_[k] >= scores_[k + 1] &&
          scores_[k] > rival_above) {
        return true;
      }
    }
    return false;
  }

  // Coarse samples over the range, then a parabola and a finer pass around
  // the best one.
  void SearchDepth(RayTrackResult* result) {
    const double rate = LargestPixelRate();
    if (!(rate > 0.0)) return;
    const double step = options_.coarse_step_px / rate;
    const int half =
        static_cast<int>(std::ceil(options_.search_range_px / options_.coarse_step_px));
    int best = 0;
    double best_score = -2.0;
    scores_.assign(static_cast<size_t>(2 * half + 1), -2.0);
    for (int i = -half; i <= half; ++i) {
      const double value = Score(depth0_ + i * step, nullptr);
      scores_[static_cast<size_t>(i + half)] = value;
      if (value > best_score) {
        best_score = value;
        best = i;
      }
    }
    if (best == -half || best == half) {
      result->outcome = RayTrackResult::Outcome::kAtRangeEnd;
      return;
    }
    if (HasRivalPeak(best, half)) {
      result->outcome = RayTrackResult::Outcome::kAmbiguous;
      return;
    }
    const size_t b = static_cast<size_t>(best + half);
    double depth =
        depth0_ + step * (best + ParabolaPeak(scores_[b - 1], scores_[b], scores_[b + 1]));
    const double fine = 0.25 * step;
    const double lo = Score(depth - fine, nullptr), mid = Score(depth, nullptr),
                 hi = Score(depth + fine, nullptr);
    depth += fine * ParabolaPeak(lo, mid, hi);
    result->score = Score(depth, &view_zncc_);
    if (result->score < options_.min_score) {
      result->outcome = RayTrackResult::Outcome::kLowScore;
      return;
    }
    result->outcome = RayTrackResult::Outcome::kRefined;
    result->xyz = centre_ + depth * ray_;
    depth_ = depth;
  }

  // The refined point's projection in every view whose patch correlates.
  void WriteProjections(const Point3D& point, RayTrackResult* result) {
    for (size_t q = 0; q < queries_.size(); ++q) {
      const size_t k = queries_[q].element;
      Eigen::Vector2d xy;
      const Image& image = model_.GetImage(point.track[k].image_id);
      if (view_zncc_[q] < options_.min_view_zncc ||
          !model_.CameraOf(image).ProjectPoint(image.cam_from_world * result->xyz, &xy)) {
        result->uncorrelated.push_back(k);
        continue;
      }
      if (options_.project_keypoints) {
        result->new_xy[k] = xy;
      } else if (options_.measure_keypoints &&
                 !IsFixedKeypoint(options_.fixed_keypoints_below, point.track[k])) {
        const Eigen::Vector2d shift = MeasureShift(queries_[q]);
        if (KeepsKeypoint(queries_[q], shift, result->new_xy[k] - xy)) continue;
        // A whole move assigns the measurement itself, bit for bit.
        const Eigen::Vector2d measured = xy + shift;
        Eigen::Vector2d& keypoint = result->new_xy[k];
        keypoint = options_.measure_blend == 1.0
                       ? measured
                       : Eigen::Vector2d(keypoint + options_.measure_blend * (measured - keypoint));
      }
    }
  }

  // Whether the keypoint at `kept` (from the projection) stays: the measured
  // shift lies within min_measure_move_px of it, or the warped patch
  // correlates there within min_measure_gain of the measured shift. Call
  // after MeasureShift, whose projection of the patch it reuses.
  bool KeepsKeypoint(const Query& query, const Eigen::Vector2d& measured,
                     const Eigen::Vector2d& kept) {
    if ((measured - kept).norm() < options_.min_measure_move_px) return true;
    if (!(options_.min_measure_gain > 0.0) || projected_.size() != patch_.size()) return false;
    return ShiftedZncc(query, measured) - ShiftedZncc(query, kept) < options_.min_measure_gain;
  }

  // ZNCC of the warped reference patch shifted by `shift` in the query.
  double ShiftedZncc(const Query& query, const Eigen::Vector2d& shift) {
    warped_.clear();
    for (const Eigen::Vector2d& xy : projected_) warped_.push_back(query.image->Sample(xy + shift));
    if (!(Normalize(&warped_) > 1e-6)) return -1.0;
    double value = 0.0;
    for (size_t i = 0; i < patch_.size(); ++i) value += patch_[i] * warped_[i];
    return value / static_cast<double>(patch_.size());
  }

  // The query's own measurement: the shift of the warped patch, around the
  // refined point's projection, that correlates best (grid, then a parabola
  // per axis). Zero when the patch leaves the view.
  Eigen::Vector2d MeasureShift(const Query& query) {
    if (!ProjectPatch(query, depth_, &projected_)) {
      projected_.clear();
      return Eigen::Vector2d::Zero();
    }
    const double step = options_.measure_step_px;
    const int half = static_cast<int>(std::round(options_.measure_range_px / step));
    const int size = 2 * half + 1;
    grid_.assign(static_cast<size_t>(size * size), std::numeric_limits<double>::quiet_NaN());
    auto value_at = [&](int ix, int iy) {
      const Eigen::Vector2d shift(ix * step, iy * step);
      if (std::abs(ix) > half || std::abs(iy) > half) return ShiftedZncc(query, shift);
      double& value = grid_[static_cast<size_t>((iy + half) * size + ix + half)];
      if (std::isnan(value)) value = ShiftedZncc(query, shift);
      return value;
    };
    int bx = 0, by = 0;
    double best_value = value_at(0, 0);
    for (int y = -half; y <= half; ++y) {
      for (int x = -half; x <= half; ++x) {
        const double value = value_at(x, y);
        if (value > best_value) {
          best_value = value;
          bx = x;
          by = y;
        }
      }
    }
    // Parabola fits per axis at the grid step, then at half and a quarter
    // of it around the previous estimate: the grid step alone leaves a bias
    // toward the grid that bundle adjustment would take for evidence.
    Eigen::Vector2d refined =
        ParabolaShift(value_at(bx - 1, by), value_at(bx + 1, by), value_at(bx, by - 1),
                      value_at(bx, by + 1), best_value, step) +
        Eigen::Vector2d(bx * step, by * step);
    double h = 0.5 * step;
    for (int round = 1; round < 3; ++round, h *= 0.5) {
      const Eigen::Vector2d dx(h, 0.0), dy(0.0, h);
      refined += ParabolaShift(ShiftedZncc(query, refined - dx), ShiftedZncc(query, refined + dx),
                               ShiftedZncc(query, refined - dy), ShiftedZncc(query, refined + dy),
                               ShiftedZncc(query, refined), h);
    }
    return refined;
  }

  // The peak of parabolas through the values h either side of the centre,
  // per axis.
  static Eigen::Vector2d ParabolaShift(double left, double right, double below, double above,
                                       double centre, double h) {
    return Eigen::Vector2d(h * ParabolaPeak(left, centre, right),
                           h * ParabolaPeak(below, centre, above));
  }

  // Subtracts the mean and divides by the norm / sqrt(n); returns the
  // standard deviation before (0 leaves the values centred only).
  static double Normalize(std::vector<float>* values) {
    const auto n = static_cast<double>(values->size());
    double mean = 0.0;
    for (const float v : *values) mean += v;
    mean /= n;
    double var = 0.0;
    for (float& v : *values) {
      v = static_cast<float>(v - mean);
      var += static_cast<double>(v) * v;
    }
    const double std = std::sqrt(var / n);
    if (std > 0.0) {
      for (float& v : *values) v = static_cast<float>(v / std);
    }
    return std;
  }

  const RayRefinementOptions& options_;
  const Reconstruction& model_;
  const RayImages& images_;
  const PointTree& tree_;
  const PointCloudAdaptor& cloud_;
  std::vector<Eigen::Vector2d> offsets_;
  size_t centre_index_ = 0;
  size_t reference_ = 0;
  Rigid3d world_from_ref_;
  Eigen::Vector3d centre_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d ray_ = Eigen::Vector3d::Zero();
  double depth0_ = 0.0;
  double depth_ = 0.0;  // The refined depth.
  std::vector<Eigen::Vector2d> projected_;
  std::vector<float> patch_, warped_;
  std::vector<Eigen::Vector3d> ref_dirs_;
  std::vector<Query> queries_;
  std::vector<double> scores_, view_zncc_, grid_;
  std::vector<size_t> idx_;
  std::vector<double> d2_;
};

double SecondsSinceStart(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

void RayRefinementOptions::Check() const {
  DENSESFM_CHECK_OPTION("ray refinement", patch_radius >= 1 && patch_radius <= 15);
  DENSESFM_CHECK_OPTION("ray refinement", search_range_px > 0.0);
  DENSESFM_CHECK_OPTION("ray refinement",
                        coarse_step_px > 0.0 && coarse_step_px <= search_range_px);
  DENSESFM_CHECK_OPTION("ray refinement", min_score >= -1.0 && min_score <= 1.0);
  DENSESFM_CHECK_OPTION("ray refinement", min_view_zncc >= -1.0 && min_view_zncc <= 1.0);
  DENSESFM_CHECK_OPTION("ray refinement", min_peak_margin >= 0.0 && rival_separation_px > 0.0);
  DENSESFM_CHECK_OPTION("ray refinement", min_patch_std >= 0.0);
  DENSESFM_CHECK_OPTION("ray refinement", num_normal_neighbours >= 6);
  DENSESFM_CHECK_OPTION("ray refinement", max_image_size >= 0);
  DENSESFM_CHECK_OPTION("ray refinement", measure_step_px > 0.0 && measure_range_px >= 0.0);
  DENSESFM_CHECK_OPTION("ray refinement", min_measure_gain >= 0.0);
  DENSESFM_CHECK_OPTION("ray refinement", min_measure_move_px >= 0.0);
  DENSESFM_CHECK_OPTION("ray refinement", measure_blend >= 0.0 && measure_blend <= 1.0);
}

std::string RayRefinementStats::Report() const {
  return fmt::format(
      "ray refinement: {} of {} tracks refined (mean ZNCC {:.3f}), {} observations moved by "
      "{:.3f} px on average, {} views kept, {} removed; not refined: {} flat, {} low score, {} "
      "ambiguous, "
      "{} at the range end ({} of them deleted); {:.2f} s",
      num_refined, num_tracks, mean_score, num_observations_moved, mean_movement_px, num_views_kept,
      num_views_removed, num_flat, num_low_score, num_ambiguous, num_at_range_end, num_deleted,
      seconds);
}

std::vector<point3D_t> RayRefinementTracks(const Reconstruction& reconstruction) {
  std::vector<point3D_t> point_ids;
  for (const point3D_t id : reconstruction.Points3D().InsertionOrder()) {
    if (reconstruction.Points3D().at(id).track.size() >= 2) point_ids.push_back(id);
  }
  return point_ids;
}

std::vector<RayTrackResult> RefineRayTracks(const RayRefinementOptions& options,
                                            const ImageLoader& loader, const Reconstruction& model,
                                            std::span<const point3D_t> point_ids) {
  options.Check();
  if (point_ids.empty()) return {};
  const int num_threads = ResolveThreadCount(options.num_threads);
  const RayImages images = LoadRayImages(options, loader, model, point_ids, num_threads);
  // Normals come from all of the model's points, whichever tracks are refined.
  PointCloudAdaptor cloud;
  for (const point3D_t id : model.Points3D().InsertionOrder()) {
    cloud.xyz.push_back(model.Points3D().at(id).xyz);
  }
  const PointTree tree(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16));
  std::vector<RayTrackResult> results(point_ids.size());
#pragma omp parallel num_threads(num_threads)
  {
    RayTrackRefiner refiner(options, model, images, tree, cloud);
#pragma omp for schedule(dynamic, 256)
    for (int64_t i = 0; i < static_cast<int64_t>(point_ids.size()); ++i) {
      results[static_cast<size_t>(i)] = refiner.Refine(point_ids[static_cast<size_t>(i)]);
    }
  }
  return results;
}

RayRefinementStats ApplyRayTrackResults(const RayRefinementOptions& options,
                                        std::span<const RayTrackResult> results,
                                        Reconstruction* reconstruction) {
  if (reconstruction == nullptr) ThrowError("ray refinement: no reconstruction given");
  Reconstruction& model = *reconstruction;
  RayRefinementStats stats;
  stats.num_tracks = results.size();
  double movement = 0.0, score = 0.0;
  for (const RayTrackResult& result : results) {
    using Outcome = RayTrackResult::Outcome;
    if (!model.Points3D().contains(result.point_id)) {
      ThrowError("ray refinement: result for point {}, which the model lacks", result.point_id);
    }
    stats.num_flat += result.outcome == Outcome::kFlat ? 1 : 0;
    stats.num_low_score += result.outcome == Outcome::kLowScore ? 1 : 0;
    stats.num_ambiguous += result.outcome == Outcome::kAmbiguous ? 1 : 0;
    stats.num_at_range_end += result.outcome == Outcome::kAtRangeEnd ? 1 : 0;
    if (result.outcome != Outcome::kRefined) {
      const bool flat = result.outcome == Outcome::kFlat;
      if (flat ? options.delete_flat : options.delete_inconsistent) {
        model.DeletePoint3D(result.point_id);
        ++stats.num_deleted;
      }
      continue;
    }
    Point3D& point = model.GetPoint3D(result.point_id);
    if (result.new_xy.size() != point.track.size() ||
        std::any_of(result.uncorrelated.begin(), result.uncorrelated.end(),
                    [&](size_t k) { return k >= point.track.size(); })) {
      ThrowError("ray refinement: result for point {} does not fit its track of {} views",
                 result.point_id, point.track.size());
    }
    ++stats.num_refined;
    score += result.score;
    point.xyz = result.xyz;
    for (size_t k = 0; k < point.track.size(); ++k) {
      Point2D& observation =
          model.GetImage(point.track[k].image_id).points2D.at(point.track[k].point2D_idx);
      const double moved = (observation.xy - result.new_xy[k]).norm();
      if (moved > 0.0) {
        ++stats.num_observations_moved;
        movement += moved;
      }
      observation.xy = result.new_xy[k];
    }
    if (!options.delete_inconsistent) {
      stats.num_views_kept += result.uncorrelated.size();
      continue;
    }
    std::vector<TrackElement> leaving;
    for (const size_t k : result.uncorrelated) leaving.push_back(point.track[k]);
    for (const TrackElement& element : leaving) {
      model.DeleteObservation(element.image_id, element.point2D_idx);
    }
    stats.num_views_removed += leaving.size();
  }
  if (stats.num_observations_moved > 0)
    stats.mean_movement_px = movement / stats.num_observations_moved;
  if (stats.num_refined > 0) stats.mean_score = score / stats.num_refined;
  return stats;
}

RayRefinementStats RefineTracksAlongRays(const RayRefinementOptions& options,
                                         const ImageLoader& loader,
                                         Reconstruction* reconstruction) {
  options.Check();
  if (reconstruction == nullptr) ThrowError("ray refinement: no reconstruction given");
  const auto start = std::chrono::steady_clock::now();
  const std::vector<point3D_t> point_ids = RayRefinementTracks(*reconstruction);
  const std::vector<RayTrackResult> results =
      RefineRayTracks(options, loader, *reconstruction, point_ids);
  RayRefinementStats stats = ApplyRayTrackResults(options, results, reconstruction);
  stats.seconds = SecondsSinceStart(start);
  return stats;
}

}  // namespace densesfm
