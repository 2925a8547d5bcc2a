#!/usr/bin/env bash
# Initial-SfM benchmark: densesfm (match -> map: coarse COLMAP model and the
# model after raw-match triangulation + BA) against COLMAP's own CPU SIFT
# pipeline on the same images in the same run. Prints one Markdown table row
# per model and keeps everything under OUT.
#
#   bench/initial_sfm.sh PROGRAM SCENE_DIR OUT [NUM_IMAGES] [THREADS]
#
# SCENE_DIR holds the images (directly or in images/) and gt-colmap/.
# NUM_IMAGES > 0 takes an evenly spaced subset of that many images.
# Times are wall / CPU (user+sys) seconds from /usr/bin/time; the load
# average at the start is printed because the machine is shared.
set -euo pipefail
prog="$(realpath "$1")"
scene="$(realpath "$2")"
out="$3"
num_images="${4:-0}"
threads="${5:-2}"
mkdir -p "$out"
out="$(realpath "$out")"

src="$scene/images"
[ -d "$src" ] || src="$scene"
gt="$scene/gt-colmap"
[ -d "$gt" ] || { echo "no gt-colmap in $scene" >&2; exit 1; }

# Image subset as symlinks (keeps names, so GT matching by name works).
images="$out/images"
rm -rf "$images" && mkdir -p "$images"
mapfile -t all < <(cd "$src" && ls | grep -Ei '\.(png|jpe?g|tiff?|bmp|ppm|pgm)$' | sort)
n="${#all[@]}"
if [ "$num_images" -gt 0 ] && [ "$num_images" -lt "$n" ]; then
  for ((i = 0; i < num_images; ++i)); do
    name="${all[$((i * n / num_images))]}"
    ln -s "$src/$name" "$images/$name"
  done
else
  for name in "${all[@]}"; do ln -s "$src/$name" "$images/$name"; done
fi
echo "scene $(basename "$scene"): $(ls "$images" | wc -l) images, load average: $(cut -d' ' -f1-3 /proc/loadavg)"

# timed NAME CMD...: appends "NAME wall cpu" to $out/times.txt.
: >"$out/times.txt"
timed() {
  local name="$1"; shift
  /usr/bin/time -f "%e %U %S" -o "$out/time.tmp" "$@" >"$out/$name.log" 2>&1 ||
    { echo "$name failed, see $out/$name.log" >&2; tail -n 5 "$out/$name.log" >&2; return 1; }
  awk -v n="$name" '{printf "%s %.1f %.1f\n", n, $1, $2 + $3}' "$out/time.tmp" >>"$out/times.txt"
}
t() { awk -v n="$1" '$1 == n {printf "%s / %s", $2, $3}' "$out/times.txt"; }

# --- densesfm ---
rm -rf "$out/matches" "$out/dense"
timed match "$prog" match --images "$images" --output "$out/matches" --threads "$threads"
timed map "$prog" map --images "$images" --matches "$out/matches" --output "$out/dense" \
  --threads "$threads" --work-dir "$out/dense-work"

# --- COLMAP CPU SIFT ---
rm -rf "$out/colmap" && mkdir -p "$out/colmap/sparse"
db="$out/colmap/database.db"
timed colmap_features colmap feature_extractor --database_path "$db" --image_path "$images" \
  --SiftExtraction.use_gpu 0 --SiftExtraction.num_threads "$threads"
timed colmap_matching colmap exhaustive_matcher --database_path "$db" \
  --SiftMatching.use_gpu 0 --SiftMatching.num_threads "$threads"
timed colmap_mapper colmap mapper --database_path "$db" --image_path "$images" \
  --output_path "$out/colmap/sparse" --Mapper.num_threads "$threads" || true
# Largest COLMAP model (by registered images), if any.
colmap_model=""
best=0
for m in "$out"/colmap/sparse/*/; do
  [ -f "$m/images.bin" ] || continue
  k="$("$prog" evaluate model --model "$m" --json | python3 -c \
    'import json,sys; print(json.load(sys.stdin)["num_registered_images"])')"
  if [ "$k" -gt "$best" ]; then best="$k"; colmap_model="$m"; fi
done

row() {  # label model-dir time-text
  local label="$1" model="$2" time="$3"
  if [ -z "$model" ]; then
    echo "| $label | 0/$(ls "$images" | wc -l) | 0 | 0 | 0 | 0 | 0 | - | - | - | $time |"
    return
  fi
  local poses stats
  poses="$("$prog" evaluate poses --gt "$gt" --model "$model" --json)"
  stats="$("$prog" evaluate model --model "$model" --json)"
  python3 - "$label" "$time" "$(ls "$images" | wc -l)" "$poses" "$stats" <<'EOF'
import json, sys
label, time, n, poses, stats = sys.argv[1], sys.argv[2], sys.argv[3], json.loads(sys.argv[4]), json.loads(sys.argv[5])
auc = " | ".join(f"{a['auc_percent']:.1f}" for a in poses["auc"])
print(f"| {label} | {stats['num_registered_images']}/{n} | {auc} | {stats['num_points3D']} | "
      f"{stats['mean_track_length']:.2f} | {stats['mean_reprojection_error']:.2f} | {time} |")
EOF
}

echo
echo "| model | registered | AUC@1 | @3 | @5 | @10 | @20 | points | track len | reproj px | wall / CPU s |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
row "densesfm coarse (COLMAP on quantized matches)" "$out/dense/coarse" "match $(t match), map $(t map) (all steps)"
row "densesfm triangulation + BA" "$out/dense" "see steps below"
row "COLMAP SIFT (CPU)" "$colmap_model" \
  "features $(t colmap_features), matching $(t colmap_matching), mapper $(t colmap_mapper)"
echo
python3 - "$out/dense/summary.json" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
t = s["seconds"]
print("densesfm map steps (wall s): " + ", ".join(f"{k} {v:.1f}" for k, v in t.items()))
print(f"pairs {s['num_pairs']}, raw matches {s['num_matches']}, tracks {s['num_tracks']}, "
      f"triangulated {s['num_triangulated_points']}, unregistered {s['unregistered_images']}")
EOF
echo "load average at the end: $(cut -d' ' -f1-3 /proc/loadavg)"
