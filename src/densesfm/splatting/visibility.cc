#include "densesfm/splatting/visibility.h"

#include <algorithm>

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
}

std::vector<float> ComputeSfmVisibility(const Gaussians& g, const RenderCamera<float>& cam,
                                        const VisibilityOptions& options) {
  options.Check();
  RenderSettings settings;
  RenderResult<float> r;
  ProjectAndBin(g, cam, settings, &r);
  const size_t nf = g.num_fixed;
  const int num_tiles = r.tiles_x * r.tiles_y;
  const int num_threads = omp_get_max_threads();
  // Per-thread maxima, merged at the end: deterministic without atomics.
  std::vector<float> thread_max(static_cast<size_t>(num_threads) * nf, 0.0f);
  const float stop = static_cast<float>(options.stop_transmittance);
#pragma omp parallel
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
      for (uint32_t k = r.tile_offsets[tile]; k < r.tile_offsets[tile + 1] && active > 0; ++k) {
        const uint32_t id = r.tile_ids[k];
        const Splat<float>& s = r.splats[id];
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
            T[p] *= 1.0f - alpha;
            if (T[p] <= stop) {
              done[p] = true;
              --active;
            }
          }
        }
        if (id < nf) mine[id] = std::max(mine[id], best);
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
