#include "densesfm/matching/subpixel.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

#include "densesfm/util/error.h"

namespace densesfm {
namespace {

// Bilinear sample at index coordinates (pixel centres at integers); false
// outside the image.
inline bool Sample(const cv::Mat& image, float x, float y, float* value) {
  if (!(x >= 0.f && y >= 0.f && x < image.cols - 1 && y < image.rows - 1)) return false;
  const int x0 = static_cast<int>(x), y0 = static_cast<int>(y);
  const float fx = x - x0, fy = y - y0;
  const float* r0 = image.ptr<float>(y0) + x0;
  const float* r1 = image.ptr<float>(y0 + 1) + x0;
  *value = (r0[0] * (1.f - fx) + r0[1] * fx) * (1.f - fy) + (r1[0] * (1.f - fx) + r1[1] * fx) * fy;
  return true;
}

// Zero-normalised cross-correlation of two equally long sample vectors.
double Zncc(const std::vector<float>& p, const std::vector<float>& q) {
  const double n = static_cast<double>(p.size());
  double sp = 0, sq = 0, spp = 0, sqq = 0, spq = 0;
  for (size_t k = 0; k < p.size(); ++k) {
    sp += p[k];
    sq += q[k];
    spp += static_cast<double>(p[k]) * p[k];
    sqq += static_cast<double>(q[k]) * q[k];
    spq += static_cast<double>(p[k]) * q[k];
  }
  const double vp = spp - sp * sp / n, vq = sqq - sq * sq / n;
  if (vp <= 1e-12 || vq <= 1e-12) return -1.0;
  return (spq - sp * sq / n) / std::sqrt(vp * vq);
}

// Which side of the match sits on its warp grid: the match was sampled there.
bool OnGrid(double x, double y, cv::Size grid, cv::Size original, int* i, int* j) {
  const double gx = x * grid.width / original.width - 0.5;
  const double gy = y * grid.height / original.height - 0.5;
  const double rx = std::round(gx), ry = std::round(gy);
  if (!(std::abs(gx - rx) <= 1e-3 && std::abs(gy - ry) <= 1e-3)) return false;  // Also NaN.
  if (rx < 0 || ry < 0 || rx >= grid.width || ry >= grid.height) return false;
  *i = static_cast<int>(rx);
  *j = static_cast<int>(ry);
  return true;
}

// Least-squares affine map of the warp over the 3x3 cells around (i, j), as
// d(destination original px) / d(source original px). False when too few
// neighbours are valid or the map folds.
bool LocalAffine(const cv::Mat& warp, cv::Size grid, cv::Size original, int i, int j,
                 Eigen::Matrix2d* affine) {
  Eigen::Vector2d src[9], dst[9];
  int n = 0;
  for (int dj = -1; dj <= 1; ++dj) {
    for (int di = -1; di <= 1; ++di) {
      const int ci = i + di, cj = j + dj;
      if (ci < 0 || cj < 0 || ci >= grid.width || cj >= grid.height) continue;
      const cv::Vec2f q = warp.at<cv::Vec2f>(cj, ci);
      if (!std::isfinite(q[0]) || !std::isfinite(q[1])) continue;
      src[n] = {(ci + 0.5) * original.width / grid.width,
                (cj + 0.5) * original.height / grid.height};
      dst[n] = {q[0], q[1]};
      ++n;
    }
  }
  if (n < 5) return false;
  return FitLocalAffine(std::vector<Eigen::Vector2d>(src, src + n),
                        std::vector<Eigen::Vector2d>(dst, dst + n), affine);
}

}  // namespace

void SubpixelOptions::Check() const {
  DENSESFM_CHECK_OPTION("matching", window_radius >= 1 && window_radius <= 32);
  DENSESFM_CHECK_OPTION("matching", max_shift_px > 0.0);
  DENSESFM_CHECK_OPTION("matching", max_iterations >= 1);
  DENSESFM_CHECK_OPTION("matching", min_zncc >= -1.0 && min_zncc <= 1.0);
  DENSESFM_CHECK_OPTION("matching", min_eigen_ratio >= 0.0 && min_eigen_ratio <= 1.0);
}

bool FitLocalAffine(const std::vector<Eigen::Vector2d>& src,
                    const std::vector<Eigen::Vector2d>& dst, Eigen::Matrix2d* affine,
                    double* rms_residual) {
  const size_t n = std::min(src.size(), dst.size());
  if (n < 3) return false;
  Eigen::Vector2d mean_src = Eigen::Vector2d::Zero(), mean_dst = Eigen::Vector2d::Zero();
  for (size_t k = 0; k < n; ++k) {
    mean_src += src[k];
    mean_dst += dst[k];
  }
  mean_src /= static_cast<double>(n);
  mean_dst /= static_cast<double>(n);
  Eigen::Matrix2d ss = Eigen::Matrix2d::Zero(), ds = Eigen::Matrix2d::Zero();
  for (size_t k = 0; k < n; ++k) {
    const Eigen::Vector2d p = src[k] - mean_src, q = dst[k] - mean_dst;
    ss += p * p.transpose();
    ds += q * p.transpose();
  }
  if (std::abs(ss.determinant()) < 1e-9) return false;
  *affine = ds * ss.inverse();
  if (!(affine->determinant() > 0.0 && affine->allFinite())) return false;
  if (rms_residual != nullptr) {
    double sq = 0.0;
    for (size_t k = 0; k < n; ++k) {
      sq += (*affine * (src[k] - mean_src) + mean_dst - dst[k]).squaredNorm();
    }
    *rms_residual = std::sqrt(sq / static_cast<double>(n));
  }
  return true;
}

PatchAligner::PatchAligner(const SubpixelOptions& options) : options_(options) {
  options_.Check();
  const int r = options_.window_radius;
  for (int v = -r; v <= r; ++v) {
    for (int u = -r; u <= r; ++u) {
      dx_.push_back(static_cast<float>(u));
      dy_.push_back(static_cast<float>(v));
    }
  }
  const size_t n = dx_.size();
  tmpl_.resize(n);
  value_.resize(n);
  gx_.resize(n);
  gy_.resize(n);
  ox_.resize(n);
  oy_.resize(n);
}

PatchAligner::Outcome PatchAligner::Align(const SubpixelImage& src, const SubpixelImage& dst,
                                          const Eigen::Vector2f& s, const Eigen::Vector2f& d,
                                          const Eigen::Matrix2f& L, double max_shift,
                                          Eigen::Vector2f* aligned) {
  const size_t n = dx_.size();
  for (size_t k = 0; k < n; ++k) {
    if (!Sample(src.grey, s.x() + dx_[k], s.y() + dy_[k], &tmpl_[k])) return Outcome::kLeftWindow;
  }
  // Offsets of the window in the destination, fixed by the affine map.
  for (size_t k = 0; k < n; ++k) {
    ox_[k] = L(0, 0) * dx_[k] + L(0, 1) * dy_[k];
    oy_[k] = L(1, 0) * dx_[k] + L(1, 1) * dy_[k];
  }
  auto sample_at = [&](const Eigen::Vector2f& c, bool gradients) {
    for (size_t k = 0; k < n; ++k) {
      const float x = c.x() + ox_[k], y = c.y() + oy_[k];
      if (!Sample(dst.grey, x, y, &value_[k])) return false;
      if (gradients) {
        Sample(dst.grad_x, x, y, &gx_[k]);
        Sample(dst.grad_y, x, y, &gy_[k]);
      }
    }
    return true;
  };
  if (!sample_at(d, false)) return Outcome::kLeftWindow;
  const double zncc_start = Zncc(tmpl_, value_);

  double mean_t = 0, mean_v = 0;
  for (size_t k = 0; k < n; ++k) {
    mean_t += tmpl_[k];
    mean_v += value_[k];
  }
  mean_t /= n;
  mean_v /= n;
  double var_t = 0, var_v = 0;
  for (size_t k = 0; k < n; ++k) {
    var_t += (tmpl_[k] - mean_t) * (tmpl_[k] - mean_t);
    var_v += (value_[k] - mean_v) * (value_[k] - mean_v);
  }
  if (var_t <= 1e-10 || var_v <= 1e-10) return Outcome::kAperture;
  double alpha = std::sqrt(var_t / var_v), beta = mean_t - alpha * mean_v;

  Eigen::Vector2f c = d;
  Eigen::Matrix2d gradient_matrix = Eigen::Matrix2d::Zero();
  for (int it = 0; it < options_.max_iterations; ++it) {
    if (!sample_at(c, true)) return Outcome::kLeftWindow;
    Eigen::Matrix4d h = Eigen::Matrix4d::Zero();
    Eigen::Vector4d g = Eigen::Vector4d::Zero();
    for (size_t k = 0; k < n; ++k) {
      const Eigen::Vector4d j(alpha * gx_[k], alpha * gy_[k], value_[k], 1.0);
      const double r = alpha * value_[k] + beta - tmpl_[k];
      h.selfadjointView<Eigen::Lower>().rankUpdate(j);
      g += j * r;
    }
    h = h.selfadjointView<Eigen::Lower>();
    gradient_matrix = h.topLeftCorner<2, 2>();
    const Eigen::Vector4d step = -h.ldlt().solve(g);
    if (!step.allFinite()) return Outcome::kAperture;
    c += step.head<2>().cast<float>();
    alpha += step[2];
    beta += step[3];
    if ((c - d).norm() > max_shift) return Outcome::kLeftWindow;
    if (step.head<2>().norm() < 1e-3) break;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eigen(gradient_matrix);
  const Eigen::Vector2d ev = eigen.eigenvalues();
  if (!(ev[1] > 0.0) || ev[0] < options_.min_eigen_ratio * ev[1]) return Outcome::kAperture;
  if (!sample_at(c, false)) return Outcome::kLeftWindow;
  const double zncc_end = Zncc(tmpl_, value_);
  if (zncc_end < options_.min_zncc || zncc_end < zncc_start) return Outcome::kLowZncc;
  *aligned = c;
  return Outcome::kAligned;
}

SubpixelImage MakeSubpixelImage(const cv::Mat& image, cv::Size original) {
  CV_Assert(!image.empty() && image.depth() == CV_8U);
  SubpixelImage out;
  cv::Mat grey;
  if (image.channels() == 1) {
    grey = image;
  } else {
    cv::cvtColor(image, grey, image.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
  }
  grey.convertTo(out.grey, CV_32F, 1.0 / 255.0);
  // Light smoothing against JPEG noise; gradients from the smoothed image so
  // the Gauss-Newton model matches what is sampled.
  cv::GaussianBlur(out.grey, out.grey, cv::Size(0, 0), 0.8);
  cv::Scharr(out.grey, out.grad_x, CV_32F, 1, 0, 1.0 / 32.0);
  cv::Scharr(out.grey, out.grad_y, CV_32F, 0, 1, 1.0 / 32.0);
  out.scale_x = static_cast<double>(image.cols) / original.width;
  out.scale_y = static_cast<double>(image.rows) / original.height;
  return out;
}

SubpixelStats RefineMatchesSubpixel(const DenseWarp& warp, const SubpixelImage& a,
                                    const SubpixelImage& b, const SubpixelOptions& options,
                                    std::vector<PointMatch>* matches) {
  options.Check();
  SubpixelStats stats;
  if (!warp.ok()) return stats;
  PatchAligner aligner(options);
  for (PointMatch& m : *matches) {
    int i = 0, j = 0;
    bool a_on_grid = OnGrid(m.xa, m.ya, warp.grid_a, warp.original_a, &i, &j);
    if (!a_on_grid && !OnGrid(m.xb, m.yb, warp.grid_b, warp.original_b, &i, &j)) {
      ++stats.kept;
      ++stats.no_affine;
      continue;
    }
    const cv::Mat& fwd = a_on_grid ? warp.warp_ab : warp.warp_ba;
    const SubpixelImage& src = a_on_grid ? a : b;
    const SubpixelImage& dst = a_on_grid ? b : a;
    Eigen::Matrix2d affine;
    if (fwd.empty() || !LocalAffine(fwd, a_on_grid ? warp.grid_a : warp.grid_b,
                                    a_on_grid ? warp.original_a : warp.original_b, i, j, &affine)) {
      ++stats.kept;
      ++stats.no_affine;
      continue;
    }
    // Original px -> refinement index coordinates (pixel centres at integers).
    const Eigen::Matrix2d to_dst = Eigen::Vector2d(dst.scale_x, dst.scale_y).asDiagonal();
    const Eigen::Matrix2d from_src =
        Eigen::Vector2d(1.0 / src.scale_x, 1.0 / src.scale_y).asDiagonal();
    const Eigen::Matrix2f L = (to_dst * affine * from_src).cast<float>();
    const float sx = a_on_grid ? m.xa : m.xb, sy = a_on_grid ? m.ya : m.yb;
    float& dx = a_on_grid ? m.xb : m.xa;
    float& dy = a_on_grid ? m.yb : m.ya;
    const Eigen::Vector2f s(static_cast<float>(sx * src.scale_x - 0.5),
                            static_cast<float>(sy * src.scale_y - 0.5));
    const Eigen::Vector2f d(static_cast<float>(dx * dst.scale_x - 0.5),
                            static_cast<float>(dy * dst.scale_y - 0.5));
    // The shift limit in destination refinement px.
    const double match_pixel = a_on_grid ? warp.match_pixel_b : warp.match_pixel_a;
    const double max_shift =
        options.max_shift_px * match_pixel * std::max(dst.scale_x, dst.scale_y);
    Eigen::Vector2f refined;
    using Outcome = PatchAligner::Outcome;
    const Outcome outcome = aligner.Align(src, dst, s, d, L, max_shift, &refined);
    if (outcome != Outcome::kAligned) {
      ++stats.kept;
      ++(outcome == Outcome::kLeftWindow ? stats.left_window
         : outcome == Outcome::kAperture ? stats.aperture
                                         : stats.low_zncc);
      continue;
    }
    dx = static_cast<float>((refined.x() + 0.5) / dst.scale_x);
    dy = static_cast<float>((refined.y() + 0.5) / dst.scale_y);
    ++stats.refined;
  }
  return stats;
}

}  // namespace densesfm
