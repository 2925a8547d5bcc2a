#!/usr/bin/env bash
# The bundled demo (make demo): reconstructs the twelve Barcelona Pavilion
# views in data/pavilion-chair-sample (CC-BY 2.0) with `densesfm reconstruct`,
# imports their ground-truth cameras and scores the estimated poses.
#
# Like bench/compare_colmap.sh it trains the Gaussians for 200 instead of the
# paper's 6000 iterations (bench/compare_config.json, densification schedule
# scaled to match; the visibility comes mostly from the fixed SfM Gaussians,
# docs/BENCHMARKS.md); the images are 640x360, so --max-image-size 640 matches
# them at full resolution. Everything else is the paper's default. Set
# DEMO_FULL=1 for the full schedule.
set -euo pipefail
densesfm="${1:-build/densesfm}"
root="$(cd "$(dirname "$0")/.." && pwd)"
out="${DEMO_OUTPUT:-$root/out/demo}"
sample="$root/data/pavilion-chair-sample"
rm -rf "$out"
mkdir -p "$out"

config=()
if [ -z "${DEMO_FULL:-}" ]; then
  config=(--config "$root/bench/compare_config.json")
fi

echo "== Reconstructing $sample/images"
start=$SECONDS
"$densesfm" reconstruct --images "$sample/images" --output "$out/reconstruction" \
  --max-image-size 640 --seed 0 "${config[@]}"
echo "== Reconstruction took $((SECONDS - start)) s; outputs in $out/reconstruction"
echo "== Importing the ground truth (projection matrices)"
"$densesfm" import-gt --format projmatrix --input "$sample" --output "$out/pavilion-gt"
echo "== Model statistics"
"$densesfm" evaluate model --model "$out/reconstruction/sparse"
echo "== Pose accuracy against the ground truth"
"$densesfm" evaluate poses --gt "$out/pavilion-gt" --model "$out/reconstruction/sparse"
if [ -f "$out/reconstruction/report.html" ]; then
  echo "Open $out/reconstruction/report.html in a browser for the 3D view and plots."
fi
