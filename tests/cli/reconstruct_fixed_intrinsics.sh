#!/usr/bin/env bash
# `densesfm reconstruct --camera-params ... --fix-intrinsics` on a tiny
# synthetic scene (4 views, unknown poses): the cameras of the initial model,
# of the extension and refinement stages and of the final model equal the given
# parameters bit for bit, while the poses are still estimated (AUC@5 > 50).
# The given focal length and principal point are off the scene's true ones
# (300, 160, 120), so a bundle adjustment that refined them would move them.
# Argument 1 is the densesfm program.
set -euo pipefail
prog="$1"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
fail() { echo "reconstruct_fixed_intrinsics.sh: $*" >&2; exit 1; }

if ! command -v colmap >/dev/null 2>&1; then
  echo "reconstruct_fixed_intrinsics.sh: colmap not installed, not checked"
  exit 0
fi

"$prog" synth --output "$tmp/scene" --num-images 4 --width 320 --height 240 \
  --orbit-arc 50 --supersampling 1 --num-gt-points 0 --seed 4 >/dev/null 2>&1
cat >"$tmp/config.json" <<'JSON'
{"gaussians": {"num_iterations": 100, "densify_from": 50, "densify_interval": 50,
               "densify_until": 90, "position_lr_max_steps": 100}}
JSON
params="303.7,302.9,161.3,119.4"
start=$SECONDS
"$prog" --log-level warn reconstruct --images "$tmp/scene/images" --output "$tmp/out" \
  --config "$tmp/config.json" --threads 2 --seed 3 --refine-iterations 1 \
  --camera-model PINHOLE --camera-params "$params" --fix-intrinsics >"$tmp/run.log" 2>&1 ||
  fail "run failed: $(tail -5 "$tmp/run.log")"
grep -q "registered 4 of 4 images" "$tmp/run.log" || fail "$(cat "$tmp/run.log")"

# Every camera of each model, read from cameras.bin as stored (doubles).
models=(stages/initial/model stages/extended/model stages/refined-1/model sparse)
python3 - "$params" "${models[@]/#/$tmp/out/}" <<'PY' || fail "cameras differ from --camera-params"
import struct, sys
given = [float(v) for v in sys.argv[1].split(",")]
for model in sys.argv[2:]:
    data = open(model + "/cameras.bin", "rb").read()
    (count,) = struct.unpack_from("<Q", data, 0)
    assert count == 1, (model, count)
    camera_id, model_id, width, height = struct.unpack_from("<iiQQ", data, 8)
    params = list(struct.unpack_from("<4d", data, 32))
    assert model_id == 1 and (width, height) == (320, 240), (model, model_id, width, height)
    assert params == given, (model, params, given)
PY
python3 - "$tmp/out/summary.json" <<'PY' || fail "summary.json does not record the option"
import json, sys
s = json.load(open(sys.argv[1]))
assert s["options"]["fix_intrinsics"] is True
assert s["options"]["initial_sfm"]["fix_intrinsics"] is True
ba = s["options"]["refinement"]["bundle_adjustment"]
assert not (ba["refine_focal_length"] or ba["refine_principal_point"] or ba["refine_extra_params"])
initial = next(st for st in s["stages"] if st["name"] == "initial")
cameras = initial["stats"]["cameras"]
assert [c["focal_source"] for c in cameras] == ["camera-params"], cameras
PY
auc5="$("$prog" evaluate poses --gt "$tmp/scene/sparse" --model "$tmp/out/sparse" --json |
  python3 -c 'import json,sys; print(json.load(sys.stdin)["auc"][2]["auc_percent"])')"
python3 -c "import sys; sys.exit(0 if $auc5 > 50 else 1)" || fail "AUC@5 $auc5"
echo "reconstruct_fixed_intrinsics.sh: ok ($((SECONDS - start)) s)"
