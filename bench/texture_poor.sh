#!/usr/bin/env bash
# Texture-poor, wide-baseline benchmark: every k-th view of the 363-view
# Middlebury dino hemisphere (some views upside down, black background) and
# dinoSparseRing, reconstructed by densesfm and COLMAP in the same run
# (bench/compare_colmap.sh, unknown intrinsics), pose AUC over all pairs of
# the subset (unregistered views count as failures).
#
#   bench/texture_poor.sh PROGRAM OUT
#
# Environment:
#   DATA    folder of shared scenes (default: ../shared/data beside the repository)
#   STEPS   subset steps k (default "36 24 12")
#   RING    1 to add dinoSparseRing (default 1)
#   CONFIG, DENSESFM_ARGS, THREADS as for compare_colmap.sh
# Writes OUT/scenes/dino-every-K/{images,gt-colmap} and OUT/runs/ (compare_colmap.sh's
# output, table in OUT/runs/compare.md).
set -euo pipefail
prog="$(realpath "$1")"
out="$2"
root="$(cd "$(dirname "$0")/.." && pwd)"
data="${DATA:-$root/../shared/data}"
dino="$data/middlebury-dino"
[ -d "$dino/gt-colmap" ] || { echo "texture_poor.sh: no $dino/gt-colmap (set DATA)" >&2; exit 2; }
mkdir -p "$out/scenes"
out="$(realpath "$out")"
scenes=""
for k in ${STEPS:-36 24 12}; do
  scene="dino-every-$k"
  python3 "$root/bench/subset_scene.py" "$dino" "$out/scenes/$scene" --step "$k"
  scenes="$scenes $scene"
done
if [ "${RING:-1}" = 1 ] && [ -d "$data/middlebury-dinoSparseRing/gt-colmap" ]; then
  ln -sfn "$data/middlebury-dinoSparseRing" "$out/scenes/middlebury-dinoSparseRing"
  scenes="$scenes middlebury-dinoSparseRing"
fi
DATA="$out/scenes" SCENES="$scenes" MODES=unknown bash "$root/bench/compare_colmap.sh" "$prog" "$out/runs"
