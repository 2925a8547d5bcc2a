#!/usr/bin/env bash
# `densesfm evaluate`: GT poses against themselves score 100, and bad
# arguments fail with a clear one-line message. Argument 1: the densesfm program.
set -u
prog="$1"
here="$(cd "$(dirname "$0")" && pwd)"
data="${DENSESFM_SHARED_DATA:-$here/../../../shared/data}"
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }

# Runs the program expecting failure whose stderr contains $1.
expect_error() {
  local pattern="$1"; shift
  if "$prog" "$@" >"$scratch/out" 2>"$scratch/err"; then
    fail "expected failure: $*"
  fi
  grep -q -- "$pattern" "$scratch/err" "$scratch/out" ||
    fail "message for '$*' lacks '$pattern': $(cat "$scratch/err")"
}

# Bad arguments (no shared data needed).
expect_error "required" evaluate poses --gt "$scratch"
expect_error "subcommand" evaluate
expect_error "no-such-dir: not a directory" evaluate poses --gt "$scratch/no-such-dir" --model "$scratch"
expect_error "not a COLMAP model" evaluate model --model "$scratch"
expect_error "no such file" evaluate points --gt "$scratch/missing.ply" --model "$scratch"
expect_error "--tolerances" evaluate points --gt a.ply --model b.ply --tolerances 0.01,abc
expect_error "--voxel-size" evaluate points --gt a.ply --model b.ply --voxel-size -1
expect_error "--thresholds" evaluate poses --gt "$scratch" --model "$scratch" --thresholds 0

expect_error "match store not found" evaluate matches --gt "$scratch" --matches "$scratch/none"

# A synthetic scene's match store against its own GT: nearly every match fits
# the true geometry, and a wrong GT pose makes most of them wrong.
"$prog" synth --output "$scratch/scene" --num-images 3 --width 320 --height 240 \
  --orbit-arc 20 --supersampling 1 --num-gt-points 0 --seed 5 >/dev/null 2>&1 ||
  fail "synth failed"
"$prog" --log-level warn match --images "$scratch/scene/images" --output "$scratch/matches" \
  --threads 2 >/dev/null 2>&1 || fail "match failed"
"$prog" evaluate matches --gt "$scratch/scene/sparse" --matches "$scratch/matches" --json \
  >"$scratch/matches.json" || fail "evaluate matches failed"
"$prog" model-convert --input "$scratch/scene/sparse" --output "$scratch/moved" \
  --output-type txt >/dev/null || fail "model-convert failed"
# Turn the second image (first pose line after the header) by moving its quaternion.
python3 - "$scratch/moved/images.txt" <<'PY'
import sys
path = sys.argv[1]
lines = open(path).read().split("\n")
poses = [i for i, l in enumerate(lines) if l and not l.startswith("#")][::2]
f = lines[poses[1]].split()
f[2], f[3] = str(float(f[2]) + 0.2), str(float(f[3]) + 0.1)  # qx, qy (COLMAP normalises)
lines[poses[1]] = " ".join(f)
open(path, "w").write("\n".join(lines))
PY
"$prog" evaluate matches --gt "$scratch/moved" --matches "$scratch/matches" >"$scratch/moved.txt" ||
  fail "evaluate matches (moved) failed"
python3 - "$scratch/matches.json" <<'PY' || fail "matches JSON check failed: $(cat "$scratch/matches.json")"
import json, sys
j = json.load(open(sys.argv[1]))
assert j["matched_pairs"] == 3 and j["matches"] > 1000, j
assert j["precision"] > 0.97 and j["pairs_below_95_percent"] == 0, j
assert all(p["view_angle_deg"] > 5 for p in j["pairs"]), j["pairs"]
PY
grep -q "pairs below 95 % correct *2$" "$scratch/moved.txt" ||
  fail "a turned GT view should make its two pairs wrong: $(cat "$scratch/moved.txt")"

gt="$data/middlebury-templeSparseRing/gt-colmap"
if [ ! -d "$gt" ]; then
  echo "SKIP: shared data set middlebury-templeSparseRing not found at $gt"
  exit 0
fi

"$prog" evaluate poses --gt "$gt" --model "$gt" >"$scratch/table" 2>"$scratch/err" ||
  fail "evaluate poses failed: $(cat "$scratch/err")"
cat "$scratch/table"
grep -q "registered images *16 / 16" "$scratch/table" || fail "expected 16 / 16 registered"
for t in 1 3 5 10 20; do
  grep -q "AUC@$t deg (%) *100.00$" "$scratch/table" || fail "AUC@$t is not 100"
done

# A model whose image names are not in the GT (.jpg against .png) is an error, not 0 %.
mkdir "$scratch/renamed"
cp "$gt"/*.txt "$scratch/renamed/"
sed -i 's/\.png$/.jpg/' "$scratch/renamed/images.txt"
expect_error "none of its 16 image names is in the ground truth" evaluate poses --gt "$gt" \
  --model "$scratch/renamed"
expect_error "none of its 16 image names is in the ground truth" evaluate cameras --gt "$gt" \
  --model "$scratch/renamed"

# The GT camera against itself: no error; one against a shifted principal point.
"$prog" evaluate cameras --gt "$gt" --model "$gt" >"$scratch/cameras" ||
  fail "evaluate cameras failed: $(cat "$scratch/cameras")"
grep -q "principal point error (px) *+0.00, +0.00 (0.00)" "$scratch/cameras" ||
  fail "GT camera against itself: $(cat "$scratch/cameras")"
mkdir "$scratch/shifted"
cp "$gt"/*.txt "$scratch/shifted/"
python3 - "$scratch/shifted/cameras.txt" <<'PY'
import sys
path = sys.argv[1]
lines = open(path).read().split("\n")
for i, line in enumerate(lines):
    f = line.split()
    if f and not line.startswith("#"):
        f[6] = str(float(f[6]) + 3.0)  # cx of "id PINHOLE w h fx fy cx cy"
        lines[i] = " ".join(f)
open(path, "w").write("\n".join(lines))
PY
"$prog" evaluate cameras --gt "$gt" --model "$scratch/shifted" --json >"$scratch/cameras.json" ||
  fail "evaluate cameras --json failed"
python3 - "$scratch/cameras.json" <<'PY' || fail "cameras JSON check failed"
import json, sys
j = json.load(open(sys.argv[1]))
assert len(j) == 1 and j[0]["num_images"] == 16, j
assert abs(j[0]["principal_point_error_px"][0] - 3.0) < 1e-6, j
assert abs(j[0]["principal_point_error_norm_px"] - 3.0) < 1e-6, j
assert j[0]["max_distortion_px"] == 0.0, j
PY

"$prog" evaluate poses --gt "$gt" --model "$gt" --json >"$scratch/json" ||
  fail "evaluate poses --json failed"
python3 - "$scratch/json" <<'PY' || fail "JSON check failed"
import json, sys
j = json.load(open(sys.argv[1]))
assert j["num_registered"] == 16 and j["num_pairs"] == 120, j
assert all(abs(a["auc_percent"] - 100.0) < 1e-9 for a in j["auc"]), j["auc"]
PY

"$prog" evaluate model --model "$gt" >"$scratch/model" || fail "evaluate model failed"
grep -q "registered images *16$" "$scratch/model" || fail "model stats: expected 16 images"
echo "PASS"
