#!/usr/bin/env bash
# Peak memory of `densesfm reconstruct` on a large image set built from a
# shared scene (bench/make_large_scene.cc: COUNT images of about MEGAPIXELS,
# repetitions are centre crops). Prints the per-stage peak RSS from
# summary.json, the process peak from /usr/bin/time, and registered images / points.
#
#   bench/memory.sh BUILD_DIR SCENE_IMAGES OUT [COUNT] [MEGAPIXELS] [CONFIG] [EXTRA_ARGS...]
#
# CONFIG defaults to bench/memory_config.json (default options but 8 partners
# per image instead of 20, to bound the matching time).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="$(realpath "$1")"
src="$(realpath "$2")"
out="$3"
count="${4:-50}"
megapixels="${5:-1.0}"
config="${6:-$root/bench/memory_config.json}"
shift $(( $# < 6 ? $# : 6 ))
mkdir -p "$out"
out="$(realpath "$out")"
rm -rf "$out/images" "$out/recon"
"$build/src/densesfm/matching/make_large_scene" "$src" "$out/images" "$count" "$megapixels"
echo "load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
/usr/bin/time -v -o "$out/time.txt" "$build/densesfm" reconstruct --images "$out/images" \
  --output "$out/recon" --config "$config" "$@" >"$out/reconstruct.log" 2>&1 ||
  { echo "reconstruct failed, see $out/reconstruct.log" >&2; tail -n 5 "$out/reconstruct.log" >&2; exit 1; }
echo "load average at end: $(cut -d' ' -f1-3 /proc/loadavg)"
python3 - "$out/recon/summary.json" "$out/time.txt" <<'PY'
import json, re, sys
summary = json.load(open(sys.argv[1]))
time_text = open(sys.argv[2]).read()
peak_kb = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", time_text).group(1))
wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)", time_text).group(1)
print("| stage | wall s | peak RSS MiB |")
print("|---|---|---|")
for stage in summary["stages"]:
    print(f"| {stage['name']} | {stage['wall_seconds']:.0f} | {stage['peak_rss_mb']:.0f} |")
print(f"\nprocess peak RSS {peak_kb / 1024:.0f} MiB, wall {wall}; "
      f"{summary['registered_images']}/{summary['num_images']} images registered, "
      f"{summary['points']} points, mean track length {summary['mean_track_length']:.2f}")
PY
