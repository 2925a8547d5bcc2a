#include "densesfm/splatting/rasterizer.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <omp.h>

#include "densesfm/splatting/projection.h"
#include "densesfm/splatting/raster_kernels.h"

namespace densesfm {

using namespace raster_internal;

template <typename T>
RenderCamera<T> RenderCamera<T>::FromImage(const Camera& camera, const Image& image,
                                           double scale) {
  RenderCamera<T> cam;
  cam.width = std::max(1, static_cast<int>(std::lround(camera.width * scale)));
  cam.height = std::max(1, static_cast<int>(std::lround(camera.height * scale)));
  // Scale the actual size ratio so pixel centres map consistently.
  const double sx = static_cast<double>(cam.width) / camera.width;
  const double sy = static_cast<double>(cam.height) / camera.height;
  cam.fx = static_cast<T>(camera.FocalLengthX() * sx);
  cam.fy = static_cast<T>(camera.FocalLengthY() * sy);
  cam.cx = static_cast<T>(camera.PrincipalPointX() * sx);
  cam.cy = static_cast<T>(camera.PrincipalPointY() * sy);
  cam.rotation = image.cam_from_world.rotation.toRotationMatrix().cast<T>();
  cam.translation = image.cam_from_world.translation.cast<T>();
  return cam;
}

template <typename T>
void GaussianGradients<T>::Resize(const GaussiansT<T>& g) {
  const size_t n = g.num_trainable();
  mean.assign(3 * n, T(0));
  log_scale.assign(3 * n, T(0));
  quat.assign(4 * n, T(0));
  opacity_logit.assign(n, T(0));
  sh.assign(static_cast<size_t>(g.sh_stride()) * n, T(0));
}

template <typename T>
void GaussianGradients<T>::Zero() {
  for (auto* v : {&mean, &log_scale, &quat, &opacity_logit, &sh}) {
    std::fill(v->begin(), v->end(), T(0));
  }
}

bool RasterizerHasAvx2() {
#if defined(__x86_64__) || defined(__i386__)
  static const bool has = Avx2Compiled() && __builtin_cpu_supports("avx2") &&
                          __builtin_cpu_supports("fma");
  return has;
#else
  return false;
#endif
}

namespace {

template <typename T>
bool UseAvx2(const RenderSettings& settings) {
  if constexpr (std::is_same_v<T, float>) {
    return settings.use_simd && RasterizerHasAvx2();
  } else {
    return false;
  }
}

template <typename T>
TileRect TileOf(const RenderResult<T>& r, int tile) {
  const int tx = tile % r.tiles_x, ty = tile / r.tiles_x;
  TileRect rect;
  rect.x0 = tx * kTileSize;
  rect.y0 = ty * kTileSize;
  rect.w = std::min(kTileSize, r.width - rect.x0);
  rect.h = std::min(kTileSize, r.height - rect.y0);
  return rect;
}

}  // namespace

template <typename T>
void ProjectAndBin(const GaussiansT<T>& g, const RenderCamera<T>& cam,
                   const RenderSettings& settings, RenderResult<T>* r) {
  const size_t n = g.size();
  r->width = cam.width;
  r->height = cam.height;
  r->tiles_x = (cam.width + kTileSize - 1) / kTileSize;
  r->tiles_y = (cam.height + kTileSize - 1) / kTileSize;
  r->splats.resize(n);
  r->depth.resize(n);
  const ProjectionConstants<T> pc = MakeProjectionConstants(cam, settings);
#pragma omp parallel for schedule(static, 1024) if (WorthParallel(n))
  for (size_t i = 0; i < n; ++i) {
    ProjectGaussian(g, i, cam, pc, settings.sh_degree, &r->splats[i], &r->depth[i],
                    static_cast<ProjectionState<T>*>(nullptr));
  }
  // Depth order (ties by index) once; the counting sort keeps it per tile.
  std::vector<uint32_t> order;
  order.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    if (r->splats[i].x0 <= r->splats[i].x1) order.push_back(static_cast<uint32_t>(i));
  }
  r->num_visible = order.size();
  std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) {
    return r->depth[a] < r->depth[b] || (r->depth[a] == r->depth[b] && a < b);
  });
  const int num_tiles = r->tiles_x * r->tiles_y;
  r->tile_offsets.assign(static_cast<size_t>(num_tiles) + 1, 0);
  for (uint32_t i : order) {
    const Splat<T>& s = r->splats[i];
    for (int ty = s.y0 / kTileSize; ty <= s.y1 / kTileSize; ++ty) {
      for (int tx = s.x0 / kTileSize; tx <= s.x1 / kTileSize; ++tx) {
        ++r->tile_offsets[ty * r->tiles_x + tx + 1];
      }
    }
  }
  std::partial_sum(r->tile_offsets.begin(), r->tile_offsets.end(), r->tile_offsets.begin());
  r->tile_ids.resize(r->tile_offsets.back());
  std::vector<uint32_t> cursor(r->tile_offsets.begin(), r->tile_offsets.end() - 1);
  for (uint32_t i : order) {
    const Splat<T>& s = r->splats[i];
    for (int ty = s.y0 / kTileSize; ty <= s.y1 / kTileSize; ++ty) {
      for (int tx = s.x0 / kTileSize; tx <= s.x1 / kTileSize; ++tx) {
        r->tile_ids[cursor[ty * r->tiles_x + tx]++] = i;
      }
    }
  }
}

template <typename T>
void RenderForward(const GaussiansT<T>& g, const RenderCamera<T>& cam,
                   const RenderSettings& settings, RenderResult<T>* r) {
  ProjectAndBin(g, cam, settings, r);
  const size_t num_px = static_cast<size_t>(cam.width) * cam.height;
  r->color.resize(3 * num_px);
  r->final_T.resize(num_px);
  r->last.resize(num_px);
  const int num_tiles = r->tiles_x * r->tiles_y;
  const bool simd = UseAvx2<T>(settings);
  const bool parallel = WorthParallel(r->tile_ids.size());
  const T bg[3] = {T(settings.background[0]), T(settings.background[1]),
                   T(settings.background[2])};
  auto do_tile = [&](int tile) {
    alignas(64) T T_buf[kTilePixels];
    alignas(64) T C_buf[3 * kTilePixels];
    alignas(64) int32_t last[kTilePixels];
    const TileRect rect = TileOf(*r, tile);
    const uint32_t* ids = r->tile_ids.data() + r->tile_offsets[tile];
    const int count = static_cast<int>(r->tile_offsets[tile + 1] - r->tile_offsets[tile]);
    if constexpr (std::is_same_v<T, float>) {
      if (simd) {
        ForwardTileAvx2(r->splats.data(), ids, count, rect, T_buf, C_buf, last);
      } else {
        ForwardTileScalar(r->splats.data(), ids, count, rect, T_buf, C_buf, last);
      }
    } else {
      ForwardTileScalar(r->splats.data(), ids, count, rect, T_buf, C_buf, last);
    }
    for (int y = 0; y < rect.h; ++y) {
      for (int x = 0; x < rect.w; ++x) {
        const int p = y * kTileSize + x;
        const size_t q = static_cast<size_t>(rect.y0 + y) * cam.width + rect.x0 + x;
        for (int c = 0; c < 3; ++c) r->color[3 * q + c] = C_buf[c * kTilePixels + p] + T_buf[p] * bg[c];
        r->final_T[q] = T_buf[p];
        r->last[q] = last[p];
      }
    }
  };
  if (settings.deterministic) {
#pragma omp parallel for schedule(static) if (parallel)
    for (int tile = 0; tile < num_tiles; ++tile) do_tile(tile);
  } else {
#pragma omp parallel for schedule(dynamic, 4) if (parallel)
    for (int tile = 0; tile < num_tiles; ++tile) do_tile(tile);
  }
}

template <typename T>
void RenderBackward(const GaussiansT<T>& g, const RenderCamera<T>& cam,
                    const RenderSettings& settings, const RenderResult<T>& r,
                    const std::vector<T>& d_color, GaussianGradients<T>* grads,
                    std::vector<T>* mean2d_ndc_norm) {
  const size_t n = g.size();
  const int num_tiles = r.tiles_x * r.tiles_y;
  const bool simd = UseAvx2<T>(settings);
  const T bg[3] = {T(settings.background[0]), T(settings.background[1]),
                   T(settings.background[2])};
  // Per-entry splat gradients, then summed per Gaussian in tile order: the
  // result is bit-identical for any schedule and thread count.
  const size_t num_entries = r.tile_ids.size();
  const bool parallel = WorthParallel(num_entries);
  std::vector<T> entry_grads(num_entries * kSplatGradSize);
  auto do_tile = [&](int tile) {
    const int count = static_cast<int>(r.tile_offsets[tile + 1] - r.tile_offsets[tile]);
    if (count == 0) return;
    alignas(64) T final_T[kTilePixels];
    alignas(64) T g_C[3 * kTilePixels];
    alignas(64) int32_t last[kTilePixels];
    const TileRect rect = TileOf(r, tile);
    for (int p = 0; p < kTilePixels; ++p) {
      final_T[p] = T(1);
      last[p] = 0;
      g_C[p] = g_C[kTilePixels + p] = g_C[2 * kTilePixels + p] = T(0);
    }
    for (int y = 0; y < rect.h; ++y) {
      for (int x = 0; x < rect.w; ++x) {
        const int p = y * kTileSize + x;
        const size_t q = static_cast<size_t>(rect.y0 + y) * cam.width + rect.x0 + x;
        final_T[p] = r.final_T[q];
        last[p] = r.last[q];
        for (int c = 0; c < 3; ++c) g_C[c * kTilePixels + p] = d_color[3 * q + c];
      }
    }
    const uint32_t* ids = r.tile_ids.data() + r.tile_offsets[tile];
    T* out = entry_grads.data() + static_cast<size_t>(r.tile_offsets[tile]) * kSplatGradSize;
    if constexpr (std::is_same_v<T, float>) {
      if (simd) {
        BackwardTileAvx2(r.splats.data(), ids, count, rect, final_T, last, g_C, bg, out);
        return;
      }
    }
    BackwardTileScalar(r.splats.data(), ids, count, rect, final_T, last, g_C, bg, out);
  };
  if (settings.deterministic) {
#pragma omp parallel for schedule(static) if (parallel)
    for (int tile = 0; tile < num_tiles; ++tile) do_tile(tile);
  } else {
#pragma omp parallel for schedule(dynamic, 4) if (parallel)
    for (int tile = 0; tile < num_tiles; ++tile) do_tile(tile);
  }
  // Each thread owns a contiguous range of Gaussians and adds their entries
  // in tile order.
  std::vector<T> splat_grads(n * kSplatGradSize, T(0));
#pragma omp parallel if (parallel)
  {
    const size_t nt = static_cast<size_t>(omp_get_num_threads());
    const size_t t = static_cast<size_t>(omp_get_thread_num());
    const size_t lo = n * t / nt, hi = n * (t + 1) / nt;
    for (size_t e = 0; e < num_entries; ++e) {
      const size_t id = r.tile_ids[e];
      if (id < lo || id >= hi) continue;
      const T* src = entry_grads.data() + e * kSplatGradSize;
      T* dst = splat_grads.data() + id * kSplatGradSize;
      for (int j = 0; j < kSplatGradSize; ++j) dst[j] += src[j];
    }
  }
  const ProjectionConstants<T> pc = MakeProjectionConstants(cam, settings);
  if (mean2d_ndc_norm != nullptr) mean2d_ndc_norm->assign(g.num_trainable(), T(0));
#pragma omp parallel for schedule(static, 1024) if (WorthParallel(n))
  for (size_t i = g.num_fixed; i < n; ++i) {
    const Splat<T>& s = r.splats[i];
    if (s.x0 > s.x1) continue;
    const T* sg = splat_grads.data() + i * kSplatGradSize;
    if (mean2d_ndc_norm != nullptr) {
      const T gx = sg[0] * T(0.5) * T(cam.width), gy = sg[1] * T(0.5) * T(cam.height);
      (*mean2d_ndc_norm)[i - g.num_fixed] = std::sqrt(gx * gx + gy * gy);
    }
    BackpropGaussian(g, i, cam, pc, settings.sh_degree, sg, grads);
  }
}

template struct RenderCamera<float>;
template struct RenderCamera<double>;
template struct GaussianGradients<float>;
template struct GaussianGradients<double>;
template void ProjectAndBin(const GaussiansT<float>&, const RenderCamera<float>&,
                            const RenderSettings&, RenderResult<float>*);
template void ProjectAndBin(const GaussiansT<double>&, const RenderCamera<double>&,
                            const RenderSettings&, RenderResult<double>*);
template void RenderForward(const GaussiansT<float>&, const RenderCamera<float>&,
                            const RenderSettings&, RenderResult<float>*);
template void RenderForward(const GaussiansT<double>&, const RenderCamera<double>&,
                            const RenderSettings&, RenderResult<double>*);
template void RenderBackward(const GaussiansT<float>&, const RenderCamera<float>&,
                             const RenderSettings&, const RenderResult<float>&,
                             const std::vector<float>&, GaussianGradients<float>*,
                             std::vector<float>*);
template void RenderBackward(const GaussiansT<double>&, const RenderCamera<double>&,
                             const RenderSettings&, const RenderResult<double>&,
                             const std::vector<double>&, GaussianGradients<double>*,
                             std::vector<double>*);

}  // namespace densesfm
