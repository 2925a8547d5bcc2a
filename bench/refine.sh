#!/usr/bin/env bash
# Refinement benchmark.
#  1. Synthetic tracks with exact GT (refinement_test): keypoint error after
#     refinement from 1 px / 2 px noise (median; confident vs other half) and
#     throughput of the matcher settings on 2 threads.
#  2. A shared scene: densesfm match -> map --known-poses -> refine, in
#     known-pose mode and in full mode (poses and focal length refined), with
#     points, observations and mean reprojection error before refinement and
#     after each iteration, tracks/s, BA time, pose AUC and peak RSS.
#
#   bench/refine.sh PROGRAM SCENE_DIR OUT [THREADS]
#
# PROGRAM is build/densesfm; the test binary is taken from the same build.
# SCENE_DIR holds the images (directly or in images/) and gt-colmap/.
set -euo pipefail
prog="$(realpath "$1")"
scene="$(realpath "$2")"
out="$3"
threads="${4:-2}"
mkdir -p "$out"
out="$(realpath "$out")"
build="$(dirname "$prog")"
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg)"

echo "## synthetic GT tracks (6 views, 20 degree arc)"
"$build/src/densesfm/refinement/refinement_test" \
  --gtest_filter='TrackRefinement.RefinesNoisy*:TrackRefinement.FineStage*:TrackRefinement.Throughput' |
  grep -E "noise|tracks/s" || true

src="$scene/images"
[ -d "$src" ] || src="$scene"
gt="$scene/gt-colmap"
[ -d "$gt" ] || { echo "no gt-colmap in $scene" >&2; exit 1; }
echo "## scene $(basename "$scene"): $(ls "$src" | grep -Eic '\.(png|jpe?g)$') images"

# timed NAME CMD...: "NAME wall cpu peak_rss_MB" into $out/times.txt.
: >"$out/times.txt"
timed() {
  local name="$1"; shift
  /usr/bin/time -f "%e %U %S %M" -o "$out/time.tmp" "$@" >"$out/$name.log" 2>&1 ||
    { echo "$name failed, see $out/$name.log" >&2; tail -n 5 "$out/$name.log" >&2; return 1; }
  awk -v n="$name" '{printf "%s %.1f %.1f %.0f\n", n, $1, $2 + $3, $4 / 1024}' "$out/time.tmp" |
    tee -a "$out/times.txt"
}

[ -d "$out/matches" ] || timed match "$prog" match --images "$src" --output "$out/matches" \
  --threads "$threads"
[ -d "$out/initial" ] || timed map "$prog" map --images "$src" --matches "$out/matches" \
  --output "$out/initial" --known-poses "$gt" --threads "$threads"
echo "(name wall_s cpu_s peak_rss_MB)"
timed refine-known "$prog" refine --images "$src" --model "$out/initial" \
  --output "$out/refined-known" --known-poses --threads "$threads"
timed refine-full "$prog" refine --images "$src" --model "$out/initial" \
  --output "$out/refined-full" --threads "$threads"

auc() {  # model -> "AUC@1/3/5"
  "$prog" evaluate poses --gt "$gt" --model "$1" --json | python3 -c '
import json, sys
d = json.load(sys.stdin)
print("/".join("%.1f" % a["auc_percent"] for a in d["auc"]))'
}
for mode in known full; do
  echo "### $mode-pose mode (pose AUC@1/3/5 after: $(auc "$out/refined-$mode"))"
  python3 - "$out/refined-$mode/refine_summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
print("| stage | points | observations | mean reproj. error (px) | tracks/s | BA rounds | BA s |")
print("|---|---|---|---|---|---|---|")
b = s["before"]
print(f"| before | {b['num_points']} | {b['num_observations']} | {b['mean_reprojection_error']:.3f} | | | |")
for i, it in enumerate(s["iterations"]):
    m = it["model"]
    print(f"| iteration {i + 1} | {m['num_points']} | {m['num_observations']} | "
          f"{m['mean_reprojection_error']:.3f} | {it['tracks_per_second']:.0f} | "
          f"{it['ba_rounds']} | {it['ba_seconds']:.2f} |")
print(f"feature maps: {s['feature_seconds']:.1f} s, {s['feature_bytes'] / 1e6:.0f} MB")
PY
done
