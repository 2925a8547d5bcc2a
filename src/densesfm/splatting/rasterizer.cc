#include "densesfm/splatting/rasterizer.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>

#include <omp.h>

#include "densesfm/splatting/projection.h"
#include "densesfm/splatting/raster_kernels.h"
#include "densesfm/util/cpu_features.h"

namespace densesfm {

using namespace raster_internal;

template <typename T>
RenderCamera<T> RenderCamera<T>::FromImage(const Camera& camera, const Image& image, double scale) {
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

bool RasterizerHasAvx2() { return Avx2Compiled() && CpuHasAvx2Fma(); }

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

// Sorts Gaussian indices (ascending on input) by depth, ties by index.
void SortByDepth(const std::vector<double>& depth, std::vector<uint32_t>* order) {
  std::stable_sort(order->begin(), order->end(),
                   [&](uint32_t a, uint32_t b) { return depth[a] < depth[b]; });
}

// float: LSD radix sort on the order-preserving bit pattern, 4 stable passes
// of 8 bits (a comparison sort costs 3 % of a training step). Stable, so
// equal depths keep index order exactly like the comparison sort.
void SortByDepth(const std::vector<float>& depth, std::vector<uint32_t>* order) {
  const size_t n = order->size();
  static thread_local std::vector<uint32_t> keys, keys_tmp, ids_tmp;
  keys.resize(n);
  keys_tmp.resize(n);
  ids_tmp.resize(n);
  for (size_t i = 0; i < n; ++i) {
    uint32_t bits;
    std::memcpy(&bits, &depth[(*order)[i]], sizeof bits);
    keys[i] = bits ^ ((bits >> 31) != 0 ? 0xFFFFFFFFu : 0x80000000u);
  }
  uint32_t* key_in = keys.data();
  uint32_t* key_out = keys_tmp.data();
  uint32_t* id_in = order->data();
  uint32_t* id_out = ids_tmp.data();
  for (int shift = 0; shift < 32; shift += 8) {
    size_t count[257] = {};
    for (size_t i = 0; i < n; ++i) ++count[((key_in[i] >> shift) & 0xFF) + 1];
    for (int b = 0; b < 256; ++b) count[b + 1] += count[b];
    for (size_t i = 0; i < n; ++i) {
      const size_t dst = count[(key_in[i] >> shift) & 0xFF]++;
      key_out[dst] = key_in[i];
      id_out[dst] = id_in[i];
    }
    std::swap(key_in, key_out);
    std::swap(id_in, id_out);
  }
  // Four passes: the result is back in *order.
}

// Counting sort of the depth-ordered splats into per-tile lists. Each thread
// takes a contiguous slice of the depth order and writes its entries after
// those of lower threads in every tile, so the lists are in depth order and
// identical for any thread count.
template <typename T>
void BinByTile(RenderResult<T>* r) {
  const int num_tiles = r->tiles_x * r->tiles_y;
  const std::vector<uint32_t>& order = r->depth_order;
  const size_t n = order.size();
  const int max_threads = WorthParallel(n) ? omp_get_max_threads() : 1;
  // Tile rectangles in depth order, gathered once: reading the splats in depth
  // order is a cache miss per splat (prefetched here), twice without this.
  struct TileSpan {
    uint16_t tx0, ty0, tx1, ty1;
  };
  static thread_local std::vector<TileSpan> spans_buffer;
  static thread_local std::vector<uint32_t> counts_buffer;
  std::vector<TileSpan>& spans = spans_buffer;
  std::vector<uint32_t>& counts = counts_buffer;  // [thread][tile], then write cursors.
  spans.resize(n);
  counts.assign(static_cast<size_t>(max_threads) * num_tiles, 0);
  r->tile_offsets.assign(static_cast<size_t>(num_tiles) + 1, 0);
#pragma omp parallel num_threads(max_threads) if (max_threads > 1)
  {
    const size_t nt = static_cast<size_t>(omp_get_num_threads());
    const size_t t = static_cast<size_t>(omp_get_thread_num());
    const size_t lo = n * t / nt, hi = n * (t + 1) / nt;
    uint32_t* mine = counts.data() + t * num_tiles;
    constexpr size_t kAhead = 8;
    for (size_t k = lo; k < hi; ++k) {
      if (k + kAhead < hi) __builtin_prefetch(&r->splats[order[k + kAhead]].x0);
      const Splat<T>& s = r->splats[order[k]];
      TileSpan& span = spans[k];
      span = {static_cast<uint16_t>(s.x0 / kTileSize), static_cast<uint16_t>(s.y0 / kTileSize),
              static_cast<uint16_t>(s.x1 / kTileSize), static_cast<uint16_t>(s.y1 / kTileSize)};
      for (int ty = span.ty0; ty <= span.ty1; ++ty) {
        for (int tx = span.tx0; tx <= span.tx1; ++tx) ++mine[ty * r->tiles_x + tx];
      }
    }
#pragma omp barrier
#pragma omp single
    {
      uint32_t total = 0;
      for (int tile = 0; tile < num_tiles; ++tile) {
        r->tile_offsets[tile] = total;
        for (size_t u = 0; u < nt; ++u) {
          const uint32_t c = counts[u * num_tiles + tile];
          counts[u * num_tiles + tile] = total;
          total += c;
        }
      }
      r->tile_offsets[num_tiles] = total;
      r->tile_ids.resize(total);
    }
    for (size_t k = lo; k < hi; ++k) {
      const TileSpan span = spans[k];
      for (int ty = span.ty0; ty <= span.ty1; ++ty) {
        for (int tx = span.tx0; tx <= span.tx1; ++tx) {
          r->tile_ids[mine[ty * r->tiles_x + tx]++] = order[k];
        }
      }
    }
  }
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
    ProjectGaussian(g, i, cam, pc, settings.sh_degree, &r->splats[i], &r->depth[i]);
  }
  // Depth order (ties by index) once; the counting sort keeps it per tile.
  std::vector<uint32_t>& order = r->depth_order;
  order.clear();
  for (size_t i = 0; i < n; ++i) {
    if (r->splats[i].x0 <= r->splats[i].x1) order.push_back(static_cast<uint32_t>(i));
  }
  r->num_visible = order.size();
  SortByDepth(r->depth, &order);
  BinByTile(r);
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
  const T bg[3] = {T(settings.background[0]), T(settings.background[1]), T(settings.background[2])};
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
        for (int c = 0; c < 3; ++c)
          r->color[3 * q + c] = C_buf[c * kTilePixels + p] + T_buf[p] * bg[c];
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
  const T bg[3] = {T(settings.background[0]), T(settings.background[1]), T(settings.background[2])};
  // Per-entry splat gradients, then summed per Gaussian in tile order: the
  // result is bit-identical for any schedule and thread count.
  const size_t num_entries = r.tile_ids.size();
  const bool parallel = WorthParallel(num_entries);
  const uint32_t first_trainable = static_cast<uint32_t>(g.num_fixed);
  // Scratch kept between calls (thread_local: trainers may run concurrently).
  // The tile kernels write every entry, so no zero-fill is needed.
  static thread_local std::vector<T> entry_grads_buffer, splat_grads_buffer;
  std::vector<T>& entry_grads = entry_grads_buffer;
  entry_grads.resize(num_entries * kSplatGradSize);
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
        BackwardTileAvx2(r.splats.data(), ids, count, first_trainable, rect, final_T, last, g_C, bg,
                         out);
        return;
      }
    }
    BackwardTileScalar(r.splats.data(), ids, count, first_trainable, rect, final_T, last, g_C, bg,
                       out);
  };
  if (settings.deterministic) {
#pragma omp parallel for schedule(static) if (parallel)
    for (int tile = 0; tile < num_tiles; ++tile) do_tile(tile);
  } else {
#pragma omp parallel for schedule(dynamic, 4) if (parallel)
    for (int tile = 0; tile < num_tiles; ++tile) do_tile(tile);
  }
  // Splat gradients of the trainable Gaussians (index i - num_fixed). Each
  // thread owns a contiguous range of them and adds their entries in tile
  // order.
  const size_t nf = g.num_fixed, num_trainable = n - nf;
  std::vector<T>& splat_grads = splat_grads_buffer;
  splat_grads.assign(num_trainable * kSplatGradSize, T(0));
#pragma omp parallel if (parallel)
  {
    const size_t nt = static_cast<size_t>(omp_get_num_threads());
    const size_t t = static_cast<size_t>(omp_get_thread_num());
    const size_t lo = nf + num_trainable * t / nt, hi = nf + num_trainable * (t + 1) / nt;
    for (size_t e = 0; e < num_entries; ++e) {
      const size_t id = r.tile_ids[e];
      if (id < lo || id >= hi) continue;
      const T* src = entry_grads.data() + e * kSplatGradSize;
      T* dst = splat_grads.data() + (id - nf) * kSplatGradSize;
      for (int j = 0; j < kSplatGradSize; ++j) dst[j] += src[j];
    }
  }
  const ProjectionConstants<T> pc = MakeProjectionConstants(cam, settings);
  if (mean2d_ndc_norm != nullptr) mean2d_ndc_norm->assign(g.num_trainable(), T(0));
#pragma omp parallel for schedule(static, 1024) if (WorthParallel(n))
  for (size_t i = g.num_fixed; i < n; ++i) {
    const Splat<T>& s = r.splats[i];
    if (s.x0 > s.x1) continue;
    const T* sg = splat_grads.data() + (i - nf) * kSplatGradSize;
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
