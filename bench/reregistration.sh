#!/usr/bin/env bash
# Re-registration benchmark: removes one image from a finished
# reconstruct run's initial model, refines it with `densesfm refine --matches`
# (which registers missing images by PnP after iteration 1), and scores the
# model with the image removed and after, against the scene's GT.
#
#   bench/reregistration.sh PROGRAM RUN_DIR IMAGE_DIR GT_MODEL IMAGE_NAME OUT [THREADS]
#
# RUN_DIR is a `densesfm reconstruct --output` folder (stages/initial/model,
# stages/matches), e.g. from bench/compare_colmap.sh.
set -euo pipefail
if [ $# -lt 6 ]; then
  echo "usage: $0 PROGRAM RUN_DIR IMAGE_DIR GT_MODEL IMAGE_NAME OUT [THREADS]" >&2
  exit 2
fi
prog="$(realpath "$1")"
run="$(realpath "$2")"
images="$(realpath "$3")"
gt="$(realpath "$4")"
name="$5"
out="$6"
threads="${7:-2}"
here="$(dirname "$(realpath "$0")")"
mkdir -p "$out"
"$prog" model-convert --input "$run/stages/initial/model" --output "$out/initial-txt" --output-type txt
python3 "$here/drop_image.py" "$out/initial-txt" "$out/dropped" "$name"
start=$(date +%s.%N)
"$prog" refine --images "$images" --model "$out/dropped" --output "$out/refined" \
  --matches "$run/stages/matches" --threads "$threads" | tee "$out/refine.log"
end=$(date +%s.%N)
echo "refine wall seconds: $(awk "BEGIN { print $end - $start }")"
for model in dropped refined; do
  echo "## $model"
  "$prog" evaluate poses --gt "$gt" --model "$out/$model" | grep -E "AUC@(1|3|5) "
done
python3 - "$out/refined/refine_summary.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1])).get("reregistration") or {}
print("registered:", r.get("registered"), "observations added:", r.get("observations_added"))
print("failed:", r.get("failed"))
PY
