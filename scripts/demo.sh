#!/usr/bin/env bash
# The bundled demo (make demo). The full reconstruction pipeline is not
# finished yet (see README "Status"), so for now the demo imports the bundled
# Pavilion ground truth, checks it with the evaluators, and renders a synthetic
# scene with exact ground truth.
set -euo pipefail
densesfm="${1:-build/densesfm}"
root="$(cd "$(dirname "$0")/.." && pwd)"
out="${DEMO_OUTPUT:-$root/out/demo}"
sample="$root/data/pavilion-chair-sample"
rm -rf "$out"
mkdir -p "$out"

echo "== Importing the ground truth of the bundled Pavilion sample (projection matrices)"
"$densesfm" import-gt --format projmatrix --input "$sample" --output "$out/pavilion-gt"
echo "== Model statistics"
"$densesfm" evaluate model --model "$out/pavilion-gt"
echo "== Pose AUC of the imported ground truth against itself (must be 100)"
"$densesfm" evaluate poses --gt "$out/pavilion-gt" --model "$out/pavilion-gt"
echo "== Synthetic scene with exact ground truth"
"$densesfm" synth --output "$out/synthetic" --num-images 6
"$densesfm" evaluate model --model "$out/synthetic/sparse"
echo "Demo outputs are in $out"
