#!/usr/bin/env bash
# Self-calibration benchmark: every scene reconstructed by densesfm and COLMAP
# with unknown intrinsics and with the GT intrinsics given and held fixed
# (bench/compare_colmap.sh), then each model's camera scored against the GT
# camera (`densesfm evaluate cameras`): focal error, principal-point error,
# the largest pixel displacement its distortion causes, and pose AUC.
#
#   bench/self_calibration.sh PROGRAM OUT
#
# Environment:
#   DATA     folder of shared scenes (default: ../shared/data beside the repository)
#   SCENES   default "dtu-scan37-17 strecha-fountain-P11 strecha-Herz-Jesus-P8"
#   MODES    default "unknown gt"
#   SKIP_RUNS=1  only tabulate the runs already in OUT/runs
#   CONFIG, DENSESFM_ARGS, THREADS as for compare_colmap.sh
# Writes OUT/runs/ (compare_colmap.sh's output) and OUT/intrinsics.md.
set -euo pipefail
prog="$(realpath "$1")"
out="$2"
root="$(cd "$(dirname "$0")/.." && pwd)"
data="${DATA:-$root/../shared/data}"
scenes="${SCENES:-dtu-scan37-17 strecha-fountain-P11 strecha-Herz-Jesus-P8}"
modes="${MODES:-unknown gt}"
mkdir -p "$out"
out="$(realpath "$out")"
if [ "${SKIP_RUNS:-0}" != 1 ]; then
  DATA="$data" SCENES="$scenes" MODES="$modes" bash "$root/bench/compare_colmap.sh" "$prog" "$out/runs"
fi
table="$out/intrinsics.md"
{
  echo "| scene | intrinsics | model | camera | focal error % (fx / fy / mean) | principal point error px | largest distortion px | AUC@1 / @3 / @5 |"
  echo "|---|---|---|---|---|---|---|---|"
} >"$table"
for scene in $scenes; do
  gt="$data/$scene/gt-colmap"
  for mode in $modes; do
    work="$out/runs/$scene-$mode"
    [ -d "$work" ] || continue
    # The COLMAP model compare_colmap.sh scored (its largest).
    colmap_model="$(cat "$work/colmap/scored-model.txt" 2>/dev/null || true)"
    for entry in "COLMAP SIFT:$colmap_model" "densesfm initial SfM:$work/densesfm/stages/initial/model" \
                 "densesfm final:$work/densesfm/sparse"; do
      label="${entry%%:*}" model="${entry#*:}"
      [ -n "$model" ] && [ -f "$model/cameras.bin" ] || continue
      cams="$("$prog" evaluate cameras --gt "$gt" --model "$model" --json)"
      poses="$("$prog" evaluate poses --gt "$gt" --model "$model" --json)"
      python3 - "$scene" "$mode" "$label" "$cams" "$poses" >>"$table" <<'PY'
import json, sys
scene, mode, label = sys.argv[1:4]
cams, poses = json.loads(sys.argv[4]), json.loads(sys.argv[5])
auc = " / ".join(f"{a['auc_percent']:.2f}" for a in poses["auc"][:3])
for c in cams:
    dx, dy = c["principal_point_error_px"]
    print(f"| {scene} | {mode} | {label} | {c['model']} | {c['focal_x_error_percent']:+.3f} / "
          f"{c['focal_y_error_percent']:+.3f} / {c['mean_focal_error_percent']:+.3f} | "
          f"{dx:+.2f}, {dy:+.2f} ({c['principal_point_error_norm_px']:.2f}) | "
          f"{c['max_distortion_px']:.2f} | {auc} |")
PY
    done
  done
done
cat "$table"
