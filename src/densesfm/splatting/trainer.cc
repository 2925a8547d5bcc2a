#include "densesfm/splatting/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>

#include <Eigen/Core>
#include <opencv2/imgproc.hpp>

#include "densesfm/splatting/loss.h"
#include "densesfm/splatting/projection.h"
#include "densesfm/splatting/raster_kernels.h"
#include "densesfm/util/error.h"

namespace densesfm {

void GaussianTrainerOptions::Check() const {
  const char* name = "gaussian trainer";
  DENSESFM_CHECK_OPTION(name, num_iterations >= 0);
  DENSESFM_CHECK_OPTION(name, resolution_scale > 0 && resolution_scale <= 1);
  DENSESFM_CHECK_OPTION(name, max_image_size >= 0);
  DENSESFM_CHECK_OPTION(name, max_sh_degree >= 0 && max_sh_degree <= 1);
  DENSESFM_CHECK_OPTION(name, sh_degree_interval > 0);
  DENSESFM_CHECK_OPTION(name, lambda_dssim >= 0 && lambda_dssim <= 1);
  DENSESFM_CHECK_OPTION(name, position_lr_init > 0 && position_lr_final > 0);
  DENSESFM_CHECK_OPTION(name, position_lr_max_steps > 0);
  DENSESFM_CHECK_OPTION(name, sh_dc_lr >= 0 && sh_rest_lr >= 0 && opacity_lr >= 0);
  DENSESFM_CHECK_OPTION(name, scaling_lr >= 0 && rotation_lr >= 0);
  DENSESFM_CHECK_OPTION(name, adam_beta1 >= 0 && adam_beta1 < 1);
  DENSESFM_CHECK_OPTION(name, adam_beta2 >= 0 && adam_beta2 < 1);
  DENSESFM_CHECK_OPTION(name, adam_epsilon > 0);
  DENSESFM_CHECK_OPTION(name, init_opacity > 0 && init_opacity < 1);
  DENSESFM_CHECK_OPTION(name, densify_from >= 1 && densify_until >= densify_from);
  DENSESFM_CHECK_OPTION(name, densify_interval > 0);
  DENSESFM_CHECK_OPTION(name, densify_grad_threshold > 0);
  DENSESFM_CHECK_OPTION(name, percent_dense > 0);
  DENSESFM_CHECK_OPTION(name, split_knn_threshold > 0);
  DENSESFM_CHECK_OPTION(name, proximity_dist_threshold > 0 && proximity_scale_threshold > 0);
  DENSESFM_CHECK_OPTION(name, prune_opacity >= 0 && prune_opacity < 1);
  DENSESFM_CHECK_OPTION(name, prune_from >= 0);
  DENSESFM_CHECK_OPTION(name, opacity_reset_start >= 1 && opacity_reset_interval > 0);
  DENSESFM_CHECK_OPTION(name, opacity_reset_value > 0 && opacity_reset_value < 1);
  DENSESFM_CHECK_OPTION(name, max_gaussians > 0);
}

namespace {

double Ms(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - since)
      .count();
}

template <typename T>
void FilterState(std::vector<T>* v, const std::vector<char>& keep, size_t stride,
                 size_t num_appended) {
  size_t out = 0;
  for (size_t i = 0; i < keep.size(); ++i) {
    if (!keep[i]) continue;
    std::copy_n(v->begin() + i * stride, stride, v->begin() + out * stride);
    ++out;
  }
  v->resize(out * stride);
  v->resize((out + num_appended) * stride, T(0));
}

void FilterGradients(GaussianGradients<float>* s, const std::vector<char>& keep, size_t sh_stride,
                     size_t num_appended) {
  FilterState(&s->mean, keep, 3, num_appended);
  FilterState(&s->log_scale, keep, 3, num_appended);
  FilterState(&s->quat, keep, 4, num_appended);
  FilterState(&s->opacity_logit, keep, 1, num_appended);
  FilterState(&s->sh, keep, sh_stride, num_appended);
}

// One Adam step over a parameter array of `stride` values per trainable
// Gaussian; column c uses learning rate lr[c]. The loop runs over blocks of
// rows with a repeated step-size pattern so it is flat and vectorised (the
// per-column loop it replaces ran scalar, 7 % of a training step). The
// gradient is zeroed as it is consumed, saving a pass for the next backward.
void AdamUpdate(float* param, float* grad, float* m, float* v, size_t rows, size_t stride,
                const double* lr, double b1, double b2, double eps, int step) {
  constexpr size_t kBlockRows = 256;
  const double bias1 = 1.0 - std::pow(b1, step);
  const float inv_sqrt_bias2 = static_cast<float>(1.0 / std::sqrt(1.0 - std::pow(b2, step)));
  std::vector<float> pattern(kBlockRows * stride);
  for (size_t q = 0; q < pattern.size(); ++q) {
    pattern[q] = static_cast<float>(lr[q % stride] / bias1);
  }
  const float fb1 = static_cast<float>(b1), fb2 = static_cast<float>(b2);
  const float feps = static_cast<float>(eps);
  const size_t num_blocks = (rows + kBlockRows - 1) / kBlockRows;
#pragma omp parallel for schedule(static, 16) if (raster_internal::WorthParallel(rows * stride))
  for (size_t b = 0; b < num_blocks; ++b) {
    const size_t begin = b * kBlockRows * stride;
    const size_t count = (std::min(rows, (b + 1) * kBlockRows) - b * kBlockRows) * stride;
    // Eigen's packet sqrt: std::sqrt's errno branch kept the plain loop scalar.
    Eigen::Map<Eigen::ArrayXf> p(param + begin, count), g(grad + begin, count);
    Eigen::Map<Eigen::ArrayXf> mb(m + begin, count), vb(v + begin, count);
    const Eigen::Map<const Eigen::ArrayXf> step_size(pattern.data(), count);
    mb = fb1 * mb + (1.0f - fb1) * g;
    vb = fb2 * vb + (1.0f - fb2) * g.square();
    p -= step_size * mb / (vb.sqrt() * inv_sqrt_bias2 + feps);
    g.setZero();
  }
}

}  // namespace

GaussianTrainer::GaussianTrainer(const Reconstruction& reconstruction,
                                 const std::vector<TrainingImage>& images,
                                 const GaussianTrainerOptions& options)
    : options_(options), rng_state_(options.seed) {
  options_.Check();
  gaussians_ = SfmGaussiansFromReconstruction(reconstruction, options_.max_sh_degree, &sfm_info_);
  // Trainable Gaussians start at the SfM points. Dense matching gives many
  // points (830k for 50 images at 1 MP), and one trainable Gaussian each
  // doubled the set far past max_gaussians; so at most the cap's remainder
  // start, but never fewer than a quarter of the points, evenly spread over
  // the point ids (their kNN scales then grow to fill the gaps).
  const size_t num_points = reconstruction.Points3D().size();
  const size_t remainder =
      options_.max_gaussians > gaussians_.size() ? options_.max_gaussians - gaussians_.size() : 0;
  const size_t num_init = std::min(num_points, std::max(remainder, num_points / 4));
  std::vector<Eigen::Vector3d> points;
  std::vector<Vector3ub> colors;
  points.reserve(num_init);
  colors.reserve(num_init);
  size_t index = 0;
  for (const auto& [id, point] : reconstruction.Points3D()) {
    // Point `index` is taken when floor(index * num_init / num_points) steps.
    if ((index + 1) * num_init / num_points > index * num_init / num_points) {
      points.push_back(point.xyz);
      colors.push_back(point.color);
    }
    ++index;
  }
  AppendTrainableGaussians(points, colors, options_.init_opacity, &gaussians_);
  for (const TrainingImage& ti : images) {
    const Image& image = reconstruction.GetImage(ti.image_id);
    const Camera& camera = reconstruction.CameraOf(image);
    if (ti.image.empty() || ti.image.type() != CV_8UC3 ||
        ti.image.cols != static_cast<int>(camera.width) ||
        ti.image.rows != static_cast<int>(camera.height)) {
      ThrowError("image '{}': training needs an 8-bit colour image of the camera size {}x{}",
                 image.name, camera.width, camera.height);
    }
    View view;
    view.image_id = ti.image_id;
    double scale = options_.resolution_scale;
    const double longest = static_cast<double>(std::max(camera.width, camera.height));
    if (options_.max_image_size > 0) scale = std::min(scale, options_.max_image_size / longest);
    view.camera = RenderCamera<float>::FromImage(camera, image, scale);
    cv::Mat resized;
    if (view.camera.width != ti.image.cols || view.camera.height != ti.image.rows) {
      cv::resize(ti.image, resized, cv::Size(view.camera.width, view.camera.height), 0, 0,
                 cv::INTER_AREA);
    } else {
      resized = ti.image;
    }
    view.target.resize(static_cast<size_t>(resized.rows) * resized.cols * 3);
    for (int y = 0; y < resized.rows; ++y) {
      for (int x = 0; x < resized.cols; ++x) {
        const cv::Vec3b bgr = resized.at<cv::Vec3b>(y, x);
        const size_t q = (static_cast<size_t>(y) * resized.cols + x) * 3;
        for (int c = 0; c < 3; ++c) view.target[q + c] = bgr[2 - c] / 255.0f;
      }
    }
    views_.push_back(std::move(view));
  }
  if (views_.empty()) ThrowError("gaussian trainer: no training images");
  // extent = 1.1 * largest distance of a camera centre from their mean (3DGS).
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const View& v : views_) mean += v.camera.Center().cast<double>();
  mean /= static_cast<double>(views_.size());
  double radius = 0.0;
  for (const View& v : views_)
    radius = std::max(radius, (v.camera.Center().cast<double>() - mean).norm());
  extent_ = radius > 0 ? 1.1 * radius : 1.0;
  grads_.Resize(gaussians_);
  adam_m_.Resize(gaussians_);
  adam_v_.Resize(gaussians_);
  grad_accum_.assign(gaussians_.num_trainable(), 0.0f);
  grad_count_.assign(gaussians_.num_trainable(), 0);
}

double GaussianTrainer::Step(int iteration) {
  iteration_ = iteration;
  if (view_cursor_ == 0 || view_cursor_ >= view_order_.size()) {
    view_order_.resize(views_.size());
    for (size_t i = 0; i < views_.size(); ++i) view_order_[i] = i;
    std::mt19937_64 rng(rng_state_++);
    std::shuffle(view_order_.begin(), view_order_.end(), rng);
    view_cursor_ = 0;
  }
  const View& view = views_[view_order_[view_cursor_++]];
  RenderSettings settings;
  settings.sh_degree =
      std::min(options_.max_sh_degree, (iteration - 1) / options_.sh_degree_interval);
  const float bg = options_.white_background ? 1.0f : 0.0f;
  settings.background[0] = settings.background[1] = settings.background[2] = bg;
  settings.deterministic = options_.deterministic;

  auto t0 = std::chrono::steady_clock::now();
  RenderResult<float>& result = render_;
  RenderForward(gaussians_, view.camera, settings, &result);
  timings_.forward += Ms(t0);
  t0 = std::chrono::steady_clock::now();
  const double loss = PhotometricLoss(result.color, view.target, view.camera.width,
                                      view.camera.height, options_.lambda_dssim, &d_color_);
  timings_.loss += Ms(t0);
  t0 = std::chrono::steady_clock::now();
  // grads_ is zero here: Resize zero-fills it and AdamUpdate clears what it reads.
  RenderBackward(gaussians_, view.camera, settings, result, d_color_, &grads_, &mean2d_);
  const size_t nf = gaussians_.num_fixed;
  for (size_t k = 0; k < mean2d_.size(); ++k) {
    const Splat<float>& s = result.splats[nf + k];
    if (s.x0 <= s.x1) {
      grad_accum_[k] += mean2d_[k];
      ++grad_count_[k];
    }
  }
  timings_.backward += Ms(t0);

  t0 = std::chrono::steady_clock::now();
  ++adam_step_;
  const double t =
      std::clamp(static_cast<double>(iteration) / options_.position_lr_max_steps, 0.0, 1.0);
  const double pos_lr = std::exp((1 - t) * std::log(options_.position_lr_init) +
                                 t * std::log(options_.position_lr_final)) *
                        extent_;
  const double b1 = options_.adam_beta1, b2 = options_.adam_beta2, eps = options_.adam_epsilon;
  const size_t rows = gaussians_.num_trainable();
  const size_t stride = static_cast<size_t>(gaussians_.sh_stride());
  auto adam = [&](std::vector<float>& param, std::vector<float>& grad, std::vector<float>& m,
                  std::vector<float>& v, size_t cols, const double* lr) {
    AdamUpdate(param.data() + nf * cols, grad.data(), m.data(), v.data(), rows, cols, lr, b1, b2,
               eps, adam_step_);
  };
  const double mean_lr[3] = {pos_lr, pos_lr, pos_lr};
  const double scale_lr[3] = {options_.scaling_lr, options_.scaling_lr, options_.scaling_lr};
  const double quat_lr[4] = {options_.rotation_lr, options_.rotation_lr, options_.rotation_lr,
                             options_.rotation_lr};
  std::vector<double> sh_lr(stride, options_.sh_rest_lr);
  std::fill_n(sh_lr.begin(), 3, options_.sh_dc_lr);  // DC band.
  adam(gaussians_.mean, grads_.mean, adam_m_.mean, adam_v_.mean, 3, mean_lr);
  adam(gaussians_.log_scale, grads_.log_scale, adam_m_.log_scale, adam_v_.log_scale, 3, scale_lr);
  adam(gaussians_.quat, grads_.quat, adam_m_.quat, adam_v_.quat, 4, quat_lr);
  adam(gaussians_.opacity_logit, grads_.opacity_logit, adam_m_.opacity_logit, adam_v_.opacity_logit,
       1, &options_.opacity_lr);
  adam(gaussians_.sh, grads_.sh, adam_m_.sh, adam_v_.sh, stride, sh_lr.data());
  timings_.adam += Ms(t0);

  t0 = std::chrono::steady_clock::now();
  if (iteration >= options_.densify_from && iteration <= options_.densify_until &&
      (iteration - options_.densify_from) % options_.densify_interval == 0) {
    DensifyAndPrune(iteration);
  }
  if (iteration >= options_.opacity_reset_start &&
      (iteration - options_.opacity_reset_start) % options_.opacity_reset_interval == 0) {
    ResetOpacity();
  }
  timings_.densify += Ms(t0);
  ++timings_.iterations;
  return loss;
}

void GaussianTrainer::Train(const std::function<void(int, double, size_t)>& progress) {
  for (int it = iteration_ + 1; it <= options_.num_iterations; ++it) {
    const double loss = Step(it);
    if (progress) progress(it, loss, gaussians_.size());
  }
}

void GaussianTrainer::ResetOpacity() {
  const float cap = static_cast<float>(Logit(options_.opacity_reset_value));
  for (size_t i = gaussians_.num_fixed; i < gaussians_.size(); ++i) {
    gaussians_.opacity_logit[i] = std::min(gaussians_.opacity_logit[i], cap);
  }
  // As 3DGS: the opacity optimiser state restarts.
  std::fill(adam_m_.opacity_logit.begin(), adam_m_.opacity_logit.end(), 0.0f);
  std::fill(adam_v_.opacity_logit.begin(), adam_v_.opacity_logit.end(), 0.0f);
}

void GaussianTrainer::ResizeState(const std::vector<char>& keep_trainable, size_t num_appended) {
  const size_t stride = static_cast<size_t>(gaussians_.sh_stride());
  FilterGradients(&adam_m_, keep_trainable, stride, num_appended);
  FilterGradients(&adam_v_, keep_trainable, stride, num_appended);
  grads_.Resize(gaussians_);
  grad_accum_.assign(gaussians_.num_trainable(), 0.0f);
  grad_count_.assign(gaussians_.num_trainable(), 0);
}

void GaussianTrainer::DensifyAndPrune(int iteration) {
  Gaussians& g = gaussians_;
  const size_t nf = g.num_fixed, nt = g.num_trainable();
  const int stride = g.sh_stride();
  const double extent = extent_;
  std::vector<float> max_scale(nt);
  for (size_t k = 0; k < nt; ++k) {
    const float* ls = &g.log_scale[3 * (nf + k)];
    max_scale[k] = std::exp(std::max({ls[0], ls[1], ls[2]}));
  }
  // kNN over all Gaussians: fixed ones may serve as neighbours.
  std::vector<Eigen::Vector3f> pts(g.size());
  for (size_t i = 0; i < g.size(); ++i) pts[i] = Eigen::Vector3f(&g.mean[3 * i]);
  std::vector<std::vector<size_t>> nbrs;
  const std::vector<double> knn = MeanKnnSquaredDistance(pts, 3, true, &nbrs);

  Gaussians added;
  added.sh_degree = g.sh_degree;
  std::vector<char> keep(nt, 1);
  std::mt19937 rng(static_cast<uint32_t>(options_.seed * 7919 + iteration));
  std::normal_distribution<float> normal(0.0f, 1.0f);
  const size_t budget = options_.max_gaussians > g.size() ? options_.max_gaussians - g.size() : 0;
  size_t grown = 0;  // Net growth so far, kept within the cap.
  std::vector<size_t> unpool_sources;
  for (size_t k = 0; k < nt; ++k) {
    const size_t i = nf + k;
    const float grad = grad_count_[k] > 0 ? grad_accum_[k] / grad_count_[k] : 0.0f;
    const bool big = max_scale[k] > options_.percent_dense * extent;
    const bool grad_hit = grad >= options_.densify_grad_threshold;
    const bool knn_split = knn[i] > options_.split_knn_threshold * extent && max_scale[k] > extent;
    if (grad_hit && !big && grown + 1 <= budget) {  // Clone.
      added.Append(&g.mean[3 * i], &g.log_scale[3 * i], &g.quat[4 * i], g.opacity_logit[i],
                   &g.sh[stride * i]);
      grown += 1;
    } else if (((grad_hit && big) || knn_split) && grown + 1 <= budget) {  // Split into 2.
      const float* q = &g.quat[4 * i];
      const float qn = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
      const Eigen::Matrix3f R = QuatToRotation(q[0] / qn, q[1] / qn, q[2] / qn, q[3] / qn);
      float ls[3];
      Eigen::Vector3f s;
      for (int j = 0; j < 3; ++j) {
        s[j] = std::exp(g.log_scale[3 * i + j]);
        ls[j] = std::log(s[j] / 1.6f);
      }
      for (int c = 0; c < 2; ++c) {
        const Eigen::Vector3f sample(normal(rng) * s[0], normal(rng) * s[1], normal(rng) * s[2]);
        const Eigen::Vector3f mu = Eigen::Vector3f(&g.mean[3 * i]) + R * sample;
        added.Append(mu.data(), ls, q, g.opacity_logit[i], &g.sh[stride * i]);
      }
      keep[k] = 0;
      grown += 1;
    }
    if (options_.proximity_unpooling && iteration <= options_.proximity_until &&
        knn[i] > options_.proximity_dist_threshold * extent &&
        max_scale[k] > options_.proximity_scale_threshold * extent) {
      unpool_sources.push_back(i);
    }
  }
  // Proximity-guided unpooling: a new Gaussian halfway to each neighbour.
  const float identity[4] = {1, 0, 0, 0};
  for (size_t s = 0; s < unpool_sources.size(); ++s) {
    for (size_t j = 0; j < 3; ++j) {
      // The literal FSGS layout pairs row s*3+j's neighbour with source (s*3+j) mod M.
      const size_t row = 3 * s + j;
      const size_t src = options_.proximity_literal_pairing
                             ? unpool_sources[row % unpool_sources.size()]
                             : unpool_sources[s];
      const std::vector<size_t>& nb = nbrs[unpool_sources[s]];
      if (j >= nb.size() || grown + 1 > budget) continue;
      const size_t n = nb[j];
      const Eigen::Vector3f mid = 0.5f * (Eigen::Vector3f(&g.mean[3 * src]) + pts[n]);
      added.Append(mid.data(), &g.log_scale[3 * n], identity,
                   n < nf ? static_cast<float>(Logit(0.99)) : g.opacity_logit[n], nullptr);
      grown += 1;
    }
  }
  // Apply: drop split originals, append the new ones with zero optimiser state.
  std::vector<char> keep_all(g.size(), 1);
  for (size_t k = 0; k < nt; ++k) keep_all[nf + k] = keep[k];
  g.Filter(keep_all);
  const size_t num_added = added.size();
  for (size_t a = 0; a < num_added; ++a) {
    g.Append(&added.mean[3 * a], &added.log_scale[3 * a], &added.quat[4 * a],
             added.opacity_logit[a], &added.sh[stride * a]);
  }
  ResizeState(keep, num_added);
  // Prune transparent trainable Gaussians.
  if (iteration >= options_.prune_from) {
    std::vector<char> keep_t(g.num_trainable(), 1), keep_g(g.size(), 1);
    const float min_logit = static_cast<float>(Logit(std::max(options_.prune_opacity, 1e-12)));
    bool any = false;
    for (size_t k = 0; k < g.num_trainable(); ++k) {
      if (g.opacity_logit[nf + k] < min_logit) {
        keep_t[k] = keep_g[nf + k] = 0;
        any = true;
      }
    }
    if (any) {
      g.Filter(keep_g);
      ResizeState(keep_t, 0);
    }
  }
}

}  // namespace densesfm
