#!/usr/bin/env bash
# The bundled demo (make demo): reconstructs the twelve Barcelona Pavilion
# views in data/pavilion-chair-sample (CC-BY 2.0) with `densesfm reconstruct`,
# imports their ground-truth cameras and scores the estimated poses.
#
# Default options; the images are 640x360, so --max-image-size 640 matches
# them at full resolution. DEMO_PRESET=paper runs the paper's schedule
# (reconstruct --preset paper).
set -euo pipefail
densesfm="${1:-build/densesfm}"
root="$(cd "$(dirname "$0")/.." && pwd)"
out="${DEMO_OUTPUT:-$root/out/demo}"
sample="$root/data/pavilion-chair-sample"
rm -rf "$out"
mkdir -p "$out"

config=()
if [ -n "${DEMO_PRESET:-}" ]; then
  config=(--preset "$DEMO_PRESET")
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
