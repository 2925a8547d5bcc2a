#include "densesfm/splatting/visibility.h"

#include <algorithm>
#include <cmath>

#include <omp.h>

#include "densesfm/splatting/projection.h"
#include "densesfm/splatting/raster_kernels.h"
#include "densesfm/util/error.h"

namespace densesfm {

using namespace raster_internal;

void VisibilityOptions::Check() const {
  DENSESFM_CHECK_OPTION("visibility", threshold > 0 && threshold < 1);
  DENSESFM_CHECK_OPTION("visibility", stop_transmittance > 0 && stop_transmittance <= 1);
  DENSESFM_CHECK_OPTION("visibility", stop_transmittance * kMaxAlpha <= threshold);
  DENSESFM_CHECK_OPTION("visibility", occluder_depth_margin >= 0 && occluder_depth_margin < 1);
  DENSESFM_CHECK_OPTION("visibility", min_sigma_px >= 0);
}

namespace {

// Multiplies T by (1 - alpha) of splat s over its part of the tile.
inline void Occlude(const Splat<float>& s, int x0, int y0, int w, int h, float stop, float* T,
                    bool* done, int* active) {
  const int ya = std::max(s.y0, y0), yb = std::min(s.y1, y0 + h - 1);
  const int xa = std::max(s.x0, x0), xb = std::min(s.x1, x0 + w - 1);
  for (int y = ya; y <= yb; ++y) {
    for (int x = xa; x <= xb; ++x) {
      const int p = (y - y0) * kTileSize + (x - x0);
      if (done[p]) continue;
      float dx, dy;
      const float power = Power(s, x, y, &dx, &dy);
      if (power > 0.0f) continue;
      const float alpha = std::min(static_cast<float>(kMaxAlpha), s.opacity * std::exp(power));
      if (alpha < static_cast<float>(kMinAlpha)) continue;
      T[p] *= 1.0f - alpha;
      if (T[p] <= stop) {
        done[p] = true;
        --*active;
      }
    }
  }
}

// Largest alpha * T of splat s over the tile's unfinished pixels.
inline float BestWeight(const Splat<float>& s, int x0, int y0, int w, int h, const float* T,
                        const bool* done) {
  const int ya = std::max(s.y0, y0), yb = std::min(s.y1, y0 + h - 1);
  const int xa = std::max(s.x0, x0), xb = std::min(s.x1, x0 + w - 1);
  float best = 0.0f;
  for (int y = ya; y <= yb; ++y) {
    for (int x = xa; x <= xb; ++x) {
      const int p = (y - y0) * kTileSize + (x - x0);
      if (done[p]) continue;
      float dx, dy;
      const float power = Power(s, x, y, &dx, &dy);
      if (power > 0.0f) continue;
      const float alpha = std::min(static_cast<float>(kMaxAlpha), s.opacity * std::exp(power));
      if (alpha < static_cast<float>(kMinAlpha)) continue;
      best = std::max(best, alpha * T[p]);
    }
  }
  return best;
}

}  // namespace

std::vector<float> ComputeSfmVisibility(const Gaussians& g_in, const RenderCamera<float>& cam,
                                        const VisibilityOptions& options) {
  options.Check();
  const size_t nf = g_in.num_fixed;
  // Widen far SfM Gaussians on a copy: sigma_px ~ s f / z for isotropic ones.
  Gaussians widened;
  const Gaussians* g = &g_in;
  if (options.min_sigma_px > 0) {
    widened = g_in;
    const float f = std::min(cam.fx, cam.fy);
    const float min_px = static_cast<float>(options.min_sigma_px);
    for (size_t i = 0; i < nf; ++i) {
      const Eigen::Vector3f mu(&widened.mean[3 * i]);
      const float z = (cam.rotation * mu + cam.translation).z();
      if (!(z > 0)) continue;
      const float min_log = std::log(min_px * z / f);
      for (int j = 0; j < 3; ++j) {
        widened.log_scale[3 * i + j] = std::max(widened.log_scale[3 * i + j], min_log);
      }
    }
    g = &widened;
  }
  RenderSettings settings;
  RenderResult<float> r;
  ProjectAndBin(*g, cam, settings, &r);
  const int num_tiles = r.tiles_x * r.tiles_y;
  const int num_threads = omp_get_max_threads();
  // Per-thread maxima, merged at the end: max is order-free, so the result
  // does not depend on the schedule or the thread count.
  std::vector<float> thread_max(static_cast<size_t>(num_threads) * nf, 0.0f);
  const float stop = static_cast<float>(options.stop_transmittance);
  const float keep = static_cast<float>(1.0 - options.occluder_depth_margin);
  const bool margin = options.occluder_depth_margin > 0;
#pragma omp parallel if (WorthParallel(r.tile_ids.size()))
  {
    float* mine = thread_max.data() + static_cast<size_t>(omp_get_thread_num()) * nf;
#pragma omp for schedule(dynamic, 4)
    for (int tile = 0; tile < num_tiles; ++tile) {
      const int tx = tile % r.tiles_x, ty = tile / r.tiles_x;
      const int x0 = tx * kTileSize, y0 = ty * kTileSize;
      const int w = std::min(kTileSize, r.width - x0), h = std::min(kTileSize, r.height - y0);
      float T[kTilePixels];
      bool done[kTilePixels];
      std::fill(T, T + kTilePixels, 1.0f);
      std::fill(done, done + kTilePixels, false);
      int active = w * h;
      const uint32_t begin = r.tile_offsets[tile], end = r.tile_offsets[tile + 1];
      // T holds the transmittance of the occluders [begin, j): the entries
      // before k, or with a margin those clearly in front of entry k. Both
      // bounds only move forward, so each occluder is applied once.
      uint32_t j = begin;
      for (uint32_t k = begin; k < end && active > 0; ++k) {
        const uint32_t id = r.tile_ids[k];
        if (id >= nf) continue;
        const float limit = keep * r.depth[id];
        while (j < k && (!margin || r.depth[r.tile_ids[j]] < limit)) {
          Occlude(r.splats[r.tile_ids[j]], x0, y0, w, h, stop, T, done, &active);
          ++j;
        }
        if (active == 0) break;
        mine[id] = std::max(mine[id], BestWeight(r.splats[id], x0, y0, w, h, T, done));
      }
    }
  }
  std::vector<float> result(nf, 0.0f);
  for (int t = 0; t < num_threads; ++t) {
    for (size_t i = 0; i < nf; ++i) result[i] = std::max(result[i], thread_max[t * nf + i]);
  }
  return result;
}

}  // namespace densesfm
