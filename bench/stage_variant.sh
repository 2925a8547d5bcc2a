#!/bin/bash
# Re-runs the later stages of one bench/compare_colmap.sh scene run with
# changed options, reusing the stages listed in KEEP (the A/B measurements of
# docs/BENCHMARKS.md), and scores the result.
#
#   bench/stage_variant.sh PROGRAM SCENE_RUN GT_MODEL OUT "KEEP" 'JSON' [reconstruct options]
#
# SCENE_RUN is one scene folder of a compare run (it holds images/, config.json
# and densesfm/stages/); KEEP names the stages to reuse ("matches initial");
# JSON is merged into that run's config.json. GT-intrinsics runs need the same
# camera options the compare run used (e.g. --camera-model PINHOLE --camera-params ...).
set -euo pipefail
if [ $# -lt 6 ]; then
  sed -n '2,11p' "$0" >&2
  exit 2
fi
prog="$1" run="$2" gt="$3" out="$4" keep="$5" variant="$6"
shift 6
[ -d "$run/densesfm/stages" ] || { echo "stage_variant.sh: $run has no densesfm/stages" >&2; exit 1; }
rm -rf "$out"
mkdir -p "$out/run/stages"
cp "$run/densesfm/.densesfm" "$out/run/"
for stage in $keep; do cp -r "$run/densesfm/stages/$stage" "$out/run/stages/"; done
python3 - "$run/config.json" "$variant" > "$out/config.json" <<'PY'
import json, sys
base = json.load(open(sys.argv[1]))
def merge(a, b):
    for k, v in b.items():
        if isinstance(v, dict) and isinstance(a.get(k), dict):
            merge(a[k], v)
        else:
            a[k] = v
merge(base, json.loads(sys.argv[2]))
print(json.dumps(base, indent=1))
PY
/usr/bin/time -f "%e s wall, %M KB peak" "$prog" reconstruct --images "$run/images" \
  --output "$out/run" --resume --single-camera --threads 2 --config "$out/config.json" "$@" \
  > "$out/log.txt" 2>&1
grep -E "sparse rescue|stages:" "$out/log.txt" || true
tail -1 "$out/log.txt"
"$prog" evaluate poses --gt "$gt" --model "$out/run/sparse"
