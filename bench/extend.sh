#!/usr/bin/env bash
# Track-extension benchmark on a scene with GT poses: densesfm match ->
# map --known-poses (pairwise tracks under the GT poses) -> extend. Prints the
# extension report (mean track length before/after, histogram, ms per
# iteration, visibility per view) and wall / CPU seconds per stage; keeps
# everything under OUT.
#
#   bench/extend.sh PROGRAM SCENE_DIR OUT [ITERATIONS] [THREADS] [TRAIN_SCALE]
#
# SCENE_DIR holds the images (directly or in images/) and gt-colmap/.
set -euo pipefail
prog="$(realpath "$1")"
scene="$(realpath "$2")"
out="$3"
iterations="${4:-200}"
threads="${5:-2}"
train_scale="${6:-0.5}"
mkdir -p "$out"
out="$(realpath "$out")"
src="$scene/images"
[ -d "$src" ] || src="$scene"
gt="$scene/gt-colmap"
[ -d "$gt" ] || { echo "no gt-colmap in $scene" >&2; exit 1; }
images="$out/images"
rm -rf "$images" && mkdir -p "$images"
for f in "$src"/*; do
  case "${f,,}" in *.png|*.jpg|*.jpeg|*.tif|*.tiff|*.bmp|*.ppm|*.pgm) ln -s "$f" "$images/";; esac
done
echo "scene $(basename "$scene"): $(ls "$images" | wc -l) images, $iterations iterations," \
  "train scale $train_scale, $threads threads, load average: $(cut -d' ' -f1-3 /proc/loadavg)"

: >"$out/times.txt"
timed() {  # NAME CMD...: appends "NAME wall cpu" to times.txt
  local name="$1"; shift
  /usr/bin/time -f "%e %U %S" -o "$out/time.tmp" "$@" >"$out/$name.log" 2>&1 ||
    { echo "$name failed, see $out/$name.log" >&2; tail -n 5 "$out/$name.log" >&2; return 1; }
  awk -v n="$name" '{printf "%s %.1f %.1f\n", n, $1, $2 + $3}' "$out/time.tmp" >>"$out/times.txt"
}

rm -rf "$out/matches" "$out/sfm" "$out/extended"
timed match "$prog" --log-level warn match --images "$images" --output "$out/matches" \
  --threads "$threads"
timed map "$prog" --log-level warn map --images "$images" --matches "$out/matches" \
  --output "$out/sfm" --known-poses "$gt" --threads "$threads"
timed extend "$prog" --log-level warn extend --images "$images" --model "$out/sfm" \
  --output "$out/extended" --iterations "$iterations" --train-scale "$train_scale" \
  --threads "$threads" --gaussians-ply "$out/gaussians.ply"
sed -n '/^track extension/,$p' "$out/extend.log"
echo "stage wall_s cpu_s"
cat "$out/times.txt"
