#!/usr/bin/env bash
# The triangulation task on a rendered scene with exact geometry: known poses
# and intrinsics, densesfm's model scored after every stage, and COLMAP 3.8's
# SIFT triangulation with the same poses (feature_extractor,
# exhaustive_matcher, point_triangulator) in the same run.
#
#   bench/triangulation.sh PROGRAM OUT
#
# Scores (docs/BENCHMARKS.md, "Triangulation"):
#   accuracy(τ)      share of points within τ of the GT mesh (exact distance)
#   completeness(τ)  share of GT surface samples with a point within τ
#   obs px           2D error of the observations against the exact
#                    correspondences of the GT depth maps (median / mean /
#                    share within 1 px)
# Environment:
#   DATA      folder of scenes (default: ../shared/data beside the repository)
#   SCENE     scene folder with images/, gt-colmap/, gt/{mesh,points}.ply and
#             gt/depth/*.npy (default: render-plaza)
#   CONFIG    JSON merged into densesfm's options
#   DENSESFM_ARGS  extra reconstruct flags
#   THREADS   threads for both programs (default 2)
#   SKIP_COLMAP=1  densesfm only
# Writes OUT/{densesfm,colmap}/..., OUT/eval/*.json and OUT/triangulation.md.
set -euo pipefail
prog="$(realpath "$1")"
out="$2"
root="$(cd "$(dirname "$0")/.." && pwd)"
data="${DATA:-$root/../shared/data}"
scene_dir="$data/${SCENE:-render-plaza}"
threads="${THREADS:-2}"
for f in images gt-colmap gt/mesh.ply gt/points.ply gt/depth; do
  [ -e "$scene_dir/$f" ] || { echo "triangulation.sh: $scene_dir/$f is missing (set DATA or SCENE)" >&2; exit 2; }
done
[ -x /usr/bin/time ] || { echo "triangulation.sh: /usr/bin/time missing (apt-get install time)" >&2; exit 2; }
mkdir -p "$out/eval"
out="$(realpath "$out")"
: >"$out/times.txt"

timed() {  # timed NAME CMD...: CMD's output in OUT/NAME.log, "NAME wall_s peak_kB" in times.txt
  local name="$1"; shift
  local code=0
  /usr/bin/time -f "%e %M" -o "$out/time.tmp" "$@" >"$out/$name.log" 2>&1 || code=$?
  echo "$name $(tail -n 1 "$out/time.tmp")" >>"$out/times.txt"
  [ "$code" -eq 0 ] || { echo "triangulation.sh: $name failed ($code), see $out/$name.log" >&2; }
  return "$code"
}

score() {  # score LABEL MODEL [BEFORE]: writes OUT/eval/LABEL.{points,obs,model}.json
  local label="$1" model="$2" before="${3:-}"
  "$prog" evaluate points --gt "$scene_dir/gt/points.ply" --mesh "$scene_dir/gt/mesh.ply" \
    --model "$model" --json >"$out/eval/$label.points.json"
  "$prog" evaluate observations --gt "$scene_dir/gt-colmap" --depth "$scene_dir/gt/depth" \
    --model "$model" ${before:+--before "$before"} --json >"$out/eval/$label.obs.json"
  "$prog" evaluate model --model "$model" --json >"$out/eval/$label.model.json"
}

# densesfm: known poses; the intrinsics come with them and stay fixed.
echo "triangulation.sh: densesfm reconstruct"
# shellcheck disable=SC2086
timed densesfm "$prog" reconstruct --images "$scene_dir/images" --output "$out/densesfm" \
  --known-poses "$scene_dir/gt-colmap" --threads "$threads" --overwrite \
  ${CONFIG:+--config "$CONFIG"} ${DENSESFM_ARGS:-}
previous=""
for stage in initial extended refined-1 refined-2; do
  model="$out/densesfm/stages/$stage/model"
  [ -f "$model/images.bin" ] || continue
  score "densesfm-$stage" "$model" "$previous"
  previous="$model"
done

# COLMAP: SIFT features and matches, triangulated with the GT poses held fixed.
if [ "${SKIP_COLMAP:-0}" != 1 ]; then
  echo "triangulation.sh: COLMAP point_triangulator"
  command -v colmap >/dev/null || { echo "triangulation.sh: colmap not found (scripts/install-deps.sh)" >&2; exit 2; }
  cdir="$out/colmap"
  rm -rf "$cdir"
  mkdir -p "$cdir/known" "$cdir/model"
  params="$(awk '!/^#/ && NF { for (i = 5; i <= NF; ++i) printf "%s%s", $i, (i < NF ? "," : ""); exit }' \
    "$scene_dir/gt-colmap/cameras.txt")"
  model_name="$(awk '!/^#/ && NF { print $2; exit }' "$scene_dir/gt-colmap/cameras.txt")"
  timed colmap-features colmap feature_extractor --database_path "$cdir/db.db" \
    --image_path "$scene_dir/images" --ImageReader.single_camera 1 \
    --ImageReader.camera_model "$model_name" --ImageReader.camera_params "$params" \
    --SiftExtraction.use_gpu 0 --SiftExtraction.num_threads "$threads"
  timed colmap-matches colmap exhaustive_matcher --database_path "$cdir/db.db" \
    --SiftMatching.use_gpu 0 --SiftMatching.num_threads "$threads"
  # The known model under the database's image and camera ids.
  cp "$scene_dir/gt-colmap/cameras.txt" "$cdir/known/cameras.txt"
  : >"$cdir/known/points3D.txt"
  sqlite3 -separator ' ' "$cdir/db.db" "SELECT image_id, name FROM images" >"$cdir/ids.txt"
  awk 'NR == FNR { id[$2] = $1; next }
       /^#/ || !NF { next }
       { if (++line % 2 == 1) { $1 = id[$10]; $9 = 1; print; print "" } }' \
    "$cdir/ids.txt" "$scene_dir/gt-colmap/images.txt" >"$cdir/known/images.txt"
  timed colmap-triangulate colmap point_triangulator --database_path "$cdir/db.db" \
    --image_path "$scene_dir/images" --input_path "$cdir/known" --output_path "$cdir/model" \
    --Mapper.ba_refine_focal_length 0 --Mapper.ba_refine_principal_point 0 \
    --Mapper.ba_refine_extra_params 0 --Mapper.num_threads "$threads"
  score colmap "$cdir/model"
fi

# The table.
table="$out/triangulation.md"
python3 - "$out" >"$table" <<'PY'
import json, os, sys
out = sys.argv[1]
times = {}
for line in open(os.path.join(out, "times.txt")):
    name, wall, kb = line.split()
    times[name] = (float(wall), int(kb))
labels = [l for l in ["densesfm-initial", "densesfm-extended", "densesfm-refined-1",
                      "densesfm-refined-2", "colmap"]
          if os.path.exists(os.path.join(out, "eval", l + ".points.json"))]
print("| model | points | track len | acc@1/2/5 cm % | compl@1/2/5 cm % | obs px median / mean | obs ≤1 px % |")
print("|---|---|---|---|---|---|---|")
for label in labels:
    load = lambda kind: json.load(open(os.path.join(out, "eval", f"{label}.{kind}.json")))
    p, o, m = load("points"), load("obs"), load("model")
    acc = " / ".join(f"{100 * a:.1f}" for a in p["accuracy"])
    com = " / ".join(f"{100 * c:.1f}" for c in p["completeness"])
    within = o["fraction_within"][o["thresholds_px"].index(1.0)]
    print(f"| {label} | {m['num_points3D']:,} | {m['mean_track_length']:.2f} | {acc} | {com} | "
          f"{o['median_px']:.3f} / {o['mean_px']:.3f} | {100 * within:.1f} |")
print()
for label in labels[1:]:
    o = json.load(open(os.path.join(out, "eval", f"{label}.obs.json")))
    c = o.get("change")
    if not c or label == "colmap":
        continue
    print(f"- {label}: {c['num_moved']:,} of {c['num_common']:,} observations moved; "
          f"{c['num_improved']:,} improved, {c['num_worsened']:,} worsened; mean error of the moved "
          f"{c['mean_before_moved_px']:.3f} -> {c['mean_after_moved_px']:.3f} px")
dense = times.get("densesfm", (0, 0))
colmap = sum(times.get(k, (0, 0))[0] for k in ["colmap-features", "colmap-matches", "colmap-triangulate"])
print(f"\nWall time: densesfm {dense[0]:.0f} s (peak {dense[1] / 1024:.0f} MB), COLMAP {colmap:.0f} s.")
PY
cat "$table"
