#!/usr/bin/env bash
# densesfm against COLMAP 3.8's CPU SIFT pipeline (feature_extractor,
# exhaustive_matcher, mapper) on the same images in the same run, for every
# scene with ground truth, with unknown intrinsics and with the GT intrinsics
# given to both (and held fixed by both).
#
#   bench/compare_colmap.sh PROGRAM OUT
#
# Environment:
#   DATA     folder of scenes (default: ../shared/data beside the repository)
#   SCENES   space-separated scene folder names (default: every folder with gt-colmap/)
#   MODES    "unknown gt" (default both)
#   CONFIG   JSON merged into densesfm's options (e.g. fewer GS iterations)
#   DENSESFM_ARGS  extra reconstruct flags (e.g. "--max-image-size 640")
#   THREADS  threads for both programs (default 2)
# Writes OUT/<scene>-<mode>/{images,colmap,densesfm,match_precision.json,...} and appends one
# Markdown row per model to OUT/compare.md (printed at the end). Wall time and
# peak RSS come from /usr/bin/time: COLMAP's are the sum of its three steps'
# wall times and the largest step's peak. Both programs share one machine,
# so run nothing else meanwhile.
set -euo pipefail
prog="$(realpath "$1")"
out="$2"
root="$(cd "$(dirname "$0")/.." && pwd)"
data="${DATA:-$root/../shared/data}"
threads="${THREADS:-2}"
modes="${MODES:-unknown gt}"
[ -d "$data" ] || { echo "compare_colmap.sh: no data folder $data (set DATA)" >&2; exit 2; }
command -v colmap >/dev/null || { echo "compare_colmap.sh: colmap not found (scripts/install-deps.sh)" >&2; exit 2; }
[ -x /usr/bin/time ] || { echo "compare_colmap.sh: /usr/bin/time missing (apt-get install time)" >&2; exit 2; }
mkdir -p "$out"
out="$(realpath "$out")"
if [ -z "${SCENES:-}" ]; then
  SCENES="$(cd "$data" && for d in */; do [ -d "$d/gt-colmap" ] && printf '%s ' "${d%/}"; done)"
fi
table="$out/compare.md"
if [ ! -f "$table" ]; then
  {
    echo "| scene | intrinsics | model | registered | AUC@1 | @3 | @5 | @10 | @20 | points | track len | reproj px | wall s | peak RSS MB |"
    echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
  } >"$table"
fi

# timed DIR NAME CMD...: runs CMD with its output in DIR/NAME.log and appends
# "NAME wall_s peak_rss_kB" to DIR/times.txt; returns CMD's exit code.
timed() {
  local dir="$1" name="$2"; shift 2
  local code=0
  /usr/bin/time -f "%e %M" -o "$dir/time.tmp" "$@" >"$dir/$name.log" 2>&1 || code=$?
  echo "$name $(tail -n 1 "$dir/time.tmp")" >>"$dir/times.txt"
  if [ "$code" -ne 0 ]; then echo "  $name failed ($code), see $dir/$name.log" >&2; fi
  return "$code"
}

# row SCENE MODE LABEL MODEL_DIR WALL_S PEAK_KB: one table row (0 registered if no model).
row() {
  local scene="$1" mode="$2" label="$3" model="$4" wall="$5" peak="$6" gt="$7" n="$8"
  local poses="{}" stats="{}"
  if [ -n "$model" ] && [ -f "$model/images.bin" ]; then
    poses="$("$prog" evaluate poses --gt "$gt" --model "$model" --json)"
    stats="$("$prog" evaluate model --model "$model" --json)"
  fi
  python3 - "$scene" "$mode" "$label" "$wall" "$peak" "$n" "$poses" "$stats" >>"$table" <<'EOF'
import json, sys
scene, mode, label, wall, peak, n = sys.argv[1:7]
poses, stats = json.loads(sys.argv[7]), json.loads(sys.argv[8])
if not stats:
    print(f"| {scene} | {mode} | {label} | 0/{n} | – | – | – | – | – | 0 | – | – | {wall} | {peak} |")
    sys.exit()
auc = " | ".join(f"{a['auc_percent']:.2f}" for a in poses["auc"])
print(f"| {scene} | {mode} | {label} | {stats['num_registered_images']}/{n} | {auc} | "
      f"{stats['num_points3D']:,} | {stats['mean_track_length']:.2f} | "
      f"{stats['mean_reprojection_error']:.2f} | {wall} | {peak} |")
EOF
}

for scene in $SCENES; do
  src="$data/$scene/images"
  [ -d "$src" ] || src="$data/$scene"
  gt="$data/$scene/gt-colmap"
  [ -d "$gt" ] || { echo "compare_colmap.sh: $scene has no gt-colmap/, skipped" >&2; continue; }
  # The GT camera: one PINHOLE line "id PINHOLE w h fx fy cx cy" (all shared scenes have one).
  mapfile -t cams < <(grep -v '^#' "$gt/cameras.txt" | awk 'NF')
  for mode in $modes; do
    work="$out/$scene-$mode"
    rm -rf "$work" && mkdir -p "$work/images"
    : >"$work/times.txt"
    # Only the image files, by symlink (names unchanged, so GT matches by name).
    (cd "$src" && ls | grep -Ei '\.(png|jpe?g)$' | sort) | while read -r name; do
      ln -s "$src/$name" "$work/images/$name"
    done
    n="$(ls "$work/images" | wc -l)"
    colmap_cam=() ; dense_cam=(--single-camera)
    config="$work/config.json"
    python3 - "$mode" "${CONFIG:-}" "$config" <<'EOF'
import json, sys
mode, base, path = sys.argv[1:4]
config = json.load(open(base)) if base else {}
def merge(dst, src):
    for k, v in src.items():
        if isinstance(v, dict): merge(dst.setdefault(k, {}), v)
        else: dst[k] = v
if mode == "gt":  # Given intrinsics stay fixed in every stage, as COLMAP's ba_refine_* 0.
    merge(config, {"initial_sfm": {"fix_intrinsics": True},
                   "refinement": {"bundle_adjustment": {"refine_focal_length": False,
                                                        "refine_extra_params": False,
                                                        "refine_principal_point": False}}})
json.dump(config, open(path, "w"), indent=1)
EOF
    if [ "$mode" = gt ]; then
      if [ "${#cams[@]}" -ne 1 ]; then echo "compare_colmap.sh: $scene has ${#cams[@]} GT cameras; gt mode needs one" >&2; continue; fi
      read -r _ model _ _ fx fy cx cy <<<"${cams[0]}"
      [ "$model" = PINHOLE ] || { echo "compare_colmap.sh: $scene GT camera is $model, not PINHOLE" >&2; continue; }
      params="$fx,$fy,$cx,$cy"
      colmap_cam=(--ImageReader.camera_model PINHOLE --ImageReader.camera_params "$params")
      dense_cam+=(--camera-model PINHOLE --camera-params "$params")
    fi
    echo "== $scene ($n images, $mode intrinsics), load $(cut -d' ' -f1-3 /proc/loadavg)"

    # --- COLMAP CPU SIFT ---
    db="$work/colmap/database.db"
    mkdir -p "$work/colmap/sparse"
    colmap_ok=1
    timed "$work" colmap_features colmap feature_extractor --database_path "$db" \
      --image_path "$work/images" --ImageReader.single_camera 1 "${colmap_cam[@]}" \
      --SiftExtraction.use_gpu 0 --SiftExtraction.num_threads "$threads" || colmap_ok=0
    [ "$colmap_ok" = 1 ] && { timed "$work" colmap_matching colmap exhaustive_matcher \
      --database_path "$db" --SiftMatching.use_gpu 0 --SiftMatching.num_threads "$threads" || colmap_ok=0; }
    refine_intrinsics=1
    [ "$mode" = gt ] && refine_intrinsics=0
    [ "$colmap_ok" = 1 ] && { timed "$work" colmap_mapper colmap mapper --database_path "$db" \
      --image_path "$work/images" --output_path "$work/colmap/sparse" --Mapper.num_threads "$threads" \
      --Mapper.ba_refine_focal_length "$refine_intrinsics" --Mapper.ba_refine_extra_params "$refine_intrinsics" \
      --Mapper.ba_refine_principal_point 0 || true; }
    colmap_model="" best=0
    for m in "$work"/colmap/sparse/*/; do
      [ -f "$m/images.bin" ] || continue
      k="$("$prog" evaluate model --model "$m" --json | python3 -c 'import json,sys; print(json.load(sys.stdin)["num_registered_images"])')"
      if [ "$k" -gt "$best" ]; then best="$k"; colmap_model="$m"; fi
    done
    # The model scored here, for scripts that tabulate the same runs further.
    echo "$colmap_model" >"$work/colmap/scored-model.txt"
    read -r colmap_wall colmap_peak < <(awk '$1 ~ /^colmap_/ {w += $2; if ($3 > p) p = $3} END {printf "%.0f %.0f\n", w, p / 1024}' "$work/times.txt")

    # --- densesfm ---
    dense_ok=1
    # shellcheck disable=SC2086  # DENSESFM_ARGS is a word list on purpose.
    timed "$work" densesfm "$prog" reconstruct --images "$work/images" --output "$work/densesfm" \
      --threads "$threads" --config "$config" "${dense_cam[@]}" ${DENSESFM_ARGS:-} || dense_ok=0
    read -r dense_wall dense_peak < <(awk '$1 == "densesfm" {printf "%.0f %.0f\n", $2, $3 / 1024}' "$work/times.txt")

    row "$scene" "$mode" "COLMAP SIFT" "$colmap_model" "$colmap_wall" "$colmap_peak" "$gt" "$n"
    # densesfm after each stage; the whole run's wall time and peak RSS on the last row.
    stages="$work/densesfm/stages"
    labels=("densesfm coarse (mapper on quantized matches)" "densesfm initial SfM (raw triangulation + BA)"
            "densesfm + extension")
    dirs=("$stages/initial/coarse" "$stages/initial/model" "$stages/extended/model")
    for r in "$stages"/refined-*/; do
      [ -d "$r" ] || continue
      r="${r%/}"
      labels+=("densesfm + refinement ${r##*-}") dirs+=("$r/model")
    done
    # Skipped stages (--skip-extension, --refine-iterations 0) have no folder;
    # the run's totals go on the last stage that ran.
    last=-1
    for i in "${!dirs[@]}"; do [ -d "${dirs[$i]}" ] && last=$i; done
    for i in "${!dirs[@]}"; do
      wall="" peak=""
      [ "$i" = "$last" ] && { wall="$dense_wall"; peak="$dense_peak"; }
      [ -d "${dirs[$i]}" ] || continue
      row "$scene" "$mode" "${labels[$i]}" "${dirs[$i]}" "$wall" "$peak" "$gt" "$n"
    done
    if [ "$dense_ok" != 1 ]; then
      echo "| $scene | $mode | densesfm failed: $(grep -m1 -i error "$work/densesfm.log" | cut -c1-80) | | | | | | | | | | $dense_wall | $dense_peak |" >>"$table"
    fi
    if [ -f "$work/densesfm/summary.json" ]; then
      python3 - "$work/densesfm/summary.json" >"$work/stage_times.txt" <<'EOF2' || true
import json, sys
s = json.load(open(sys.argv[1]))
print(", ".join(f"{st['name']} {st.get('wall_seconds', 0):.0f} s / {st.get('cpu_seconds', 0):.0f} CPU-s "
                f"({st.get('peak_rss_mb', 0):.0f} MB)" for st in s.get("stages", [])))
EOF2
      echo "   densesfm stages: $(cat "$work/stage_times.txt")"
    fi
    # The stored matches against the GT geometry (docs/BENCHMARKS.md, "Matching").
    if [ -d "$work/densesfm/stages/matches" ] &&
      "$prog" evaluate matches --gt "$gt" --matches "$work/densesfm/stages/matches" --json \
        >"$work/match_precision.json" 2>/dev/null; then
      python3 - "$work/match_precision.json" >"$work/match_precision.txt" <<'EOF2' || true
import json, sys
d = json.load(open(sys.argv[1]))
print(f"{d['matched_pairs']} pairs, {d['matches']} matches, {100 * d['precision']:.2f} % within "
      f"{d['max_sampson_px']:g} px of the GT geometry, {d['pairs_below_95_percent']} pairs below 95 %")
EOF2
      echo "   densesfm matches: $(cat "$work/match_precision.txt")"
    fi
  done
done
cat "$table"
