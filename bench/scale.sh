#!/usr/bin/env bash
# Scaling benchmark: evenly spread subsets of the 363-view Middlebury dino
# hemisphere (25, 50, 100, 200 and all 363 views by default), densesfm with
# default options and COLMAP 3.8's CPU SIFT pipeline in the same run. COLMAP
# matches the pairs densesfm selected (matches_importer), since its exhaustive
# matcher grows with all pairs. Reports wall time and peak RSS per stage,
# registered views and pose AUC@1/3/5 over all pairs of the subset, and plots
# time against matched pairs with the fitted exponent (bench/scale_report.py).
#
#   bench/scale.sh PROGRAM OUT
#
# Environment:
#   DATA     folder of shared scenes (default: ../shared/data beside the repository)
#   SIZES    view counts (default "25 50 100 200 363")
#   THREADS  threads for both programs (default 2)
#   COLMAP   0 leaves COLMAP out (default 1)
#   REUSE    1 keeps a size's finished densesfm or COLMAP run found in OUT (default 0)
#   PLOT     the SVG to write (default OUT/scale.svg)
# Writes OUT/dino-N/{images,gt-colmap,densesfm,colmap,times.txt}, OUT/scale.md,
# OUT/scale.json and the plot. Run nothing else on the machine meanwhile.
set -euo pipefail
prog="$(realpath "$1")"
out="$2"
root="$(cd "$(dirname "$0")/.." && pwd)"
data="${DATA:-$root/../shared/data}"
dino="$data/middlebury-dino"
threads="${THREADS:-2}"
[ -d "$dino/gt-colmap" ] || { echo "scale.sh: no $dino/gt-colmap (set DATA)" >&2; exit 2; }
[ -x /usr/bin/time ] || { echo "scale.sh: /usr/bin/time missing (apt-get install time)" >&2; exit 2; }
if [ "${COLMAP:-1}" = 1 ]; then
  command -v colmap >/dev/null || { echo "scale.sh: colmap not found (scripts/install-deps.sh)" >&2; exit 2; }
fi
mkdir -p "$out"
out="$(realpath "$out")"

# timed DIR NAME CMD...: runs CMD with its output in DIR/NAME.log and sets the
# line "NAME wall_s peak_rss_kB exit_code" in DIR/times.txt.
timed() {
  local dir="$1" name="$2"; shift 2
  local code=0
  /usr/bin/time -f "%e %M" -o "$dir/time.tmp" "$@" >"$dir/$name.log" 2>&1 || code=$?
  touch "$dir/times.txt"
  sed -i "/^$name /d" "$dir/times.txt"
  echo "$name $(tail -n 1 "$dir/time.tmp") $code" >>"$dir/times.txt"
  rm -f "$dir/time.tmp"
  if [ "$code" -ne 0 ]; then echo "  $name failed ($code), see $dir/$name.log" >&2; fi
  return "$code"
}

run_densesfm() {
  local dir="$1"
  if [ "${REUSE:-0}" = 1 ] && [ -f "$dir/densesfm/summary.json" ]; then return; fi
  timed "$dir" densesfm "$prog" reconstruct --images "$dir/images" --output "$dir/densesfm" \
    --threads "$threads" --overwrite || true
}

# COLMAP on the pairs densesfm selected, with the largest model kept as model/.
run_colmap() {
  local dir="$1" work="$1/colmap"
  if [ "${REUSE:-0}" = 1 ] && [ -f "$work/model/images.bin" ]; then return; fi
  local pairs="$dir/densesfm/stages/matches/pairs.txt"
  [ -f "$pairs" ] || { echo "  COLMAP skipped: $pairs missing" >&2; return; }
  rm -rf "$work" && mkdir -p "$work/sparse"
  sed -i '/^colmap_/d' "$dir/times.txt" 2>/dev/null || true
  timed "$dir" colmap_features colmap feature_extractor --database_path "$work/database.db" \
    --image_path "$dir/images" --ImageReader.single_camera 1 \
    --SiftExtraction.use_gpu 0 --SiftExtraction.num_threads "$threads" || return 0
  grep -v '^#' "$pairs" >"$work/pairs.txt"
  timed "$dir" colmap_matching colmap matches_importer --database_path "$work/database.db" \
    --match_list_path "$work/pairs.txt" --match_type pairs \
    --SiftMatching.use_gpu 0 --SiftMatching.num_threads "$threads" || return 0
  timed "$dir" colmap_mapper colmap mapper --database_path "$work/database.db" \
    --image_path "$dir/images" --output_path "$work/sparse" --Mapper.num_threads "$threads" \
    --Mapper.ba_refine_principal_point 0 || true
  local best=0 k
  for m in "$work"/sparse/*/; do
    [ -f "$m/images.bin" ] || continue
    k="$("$prog" evaluate model --model "$m" --json |
      python3 -c 'import json,sys; print(json.load(sys.stdin)["num_registered_images"])')"
    if [ "$k" -gt "$best" ]; then best="$k"; rm -rf "$work/model"; cp -r "$m" "$work/model"; fi
  done
}

for n in ${SIZES:-25 50 100 200 363}; do
  dir="$out/dino-$n"
  if [ "${REUSE:-0}" != 1 ] || [ ! -d "$dir/images" ]; then
    [ "${REUSE:-0}" = 1 ] || rm -rf "$dir"
    python3 "$root/bench/subset_scene.py" "$dino" "$dir.scene" --count "$n"
    mkdir -p "$dir"
    rm -rf "$dir/images" "$dir/gt-colmap"
    mv "$dir.scene/images" "$dir.scene/gt-colmap" "$dir.scene/names.txt" "$dir/"
    rm -rf "$dir.scene"
  fi
  echo "== dino, $n views, load $(cut -d' ' -f1-3 /proc/loadavg)"
  run_densesfm "$dir"
  [ "${COLMAP:-1}" = 1 ] && run_colmap "$dir"
done
python3 "$root/bench/scale_report.py" "$prog" "$out" "${PLOT:-$out/scale.svg}"
