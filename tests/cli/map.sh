#!/usr/bin/env bash
# `densesfm map` end to end on a tiny synthetic scene (synth -> match -> map),
# in known-pose and (when COLMAP is installed) unknown-pose mode, plus bad
# input that must fail with a one-line message and exit code 1.
# Argument 1 is the densesfm program.
set -euo pipefail
prog="$1"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
fail() { echo "map.sh: $*" >&2; exit 1; }

# Runs the program expecting exit code 1 with $1 in its messages.
expect_error() {
  local pattern="$1"; shift
  set +e
  "$prog" "$@" >"$tmp/out" 2>"$tmp/err"
  local code=$?
  set -e
  [ "$code" -eq 1 ] || fail "expected exit 1 from '$*', got $code: $(cat "$tmp/err")"
  grep -q -- "$pattern" "$tmp/err" || fail "message for '$*' lacks '$pattern': $(cat "$tmp/err")"
}

"$prog" synth --output "$tmp/scene" --num-images 4 --width 320 --height 240 \
  --orbit-arc 40 --supersampling 1 --num-gt-points 0 --seed 3 >/dev/null 2>&1
# (Seed 2 is a case where COLMAP's two-view initialisation, which refines the
# focal length from one pair, collapses it to half in about a third of the
# multi-threaded runs with the sub-pixel matches; seeds 3 and 4 map alike in
# every run.)
"$prog" --log-level warn match --images "$tmp/scene/images" --output "$tmp/matches" --threads 2 \
  >"$tmp/match.log"

check_model() {  # dir, expected registered images
  for f in cameras.bin images.bin points3D.bin coarse/images.bin summary.json; do
    [ -s "$1/$f" ] || fail "missing $1/$f"
  done
  ls -d "$1".tmp-* "$1".work >/dev/null 2>&1 && fail "temporary folders left beside $1"
  grep -q "\"num_registered_images\": $2" "$1/summary.json" || fail "$(cat "$1/summary.json")"
  "$prog" evaluate poses --gt "$tmp/scene/sparse" --model "$1" >"$tmp/eval.txt"
  # Every pair within 5 degrees: AUC@5 well above 50 on exact synthetic images.
  local auc5
  auc5="$("$prog" evaluate poses --gt "$tmp/scene/sparse" --model "$1" --json |
    python3 -c 'import json,sys; d=json.load(sys.stdin); print(d["auc"][2]["auc_percent"])')"
  python3 -c "import sys; sys.exit(0 if $auc5 > 50 else 1)" || fail "AUC@5 $auc5 for $1"
}

# Known poses: no COLMAP needed, poses come back unchanged.
"$prog" --log-level warn map --images "$tmp/scene/images" --matches "$tmp/matches" \
  --output "$tmp/known" --known-poses "$tmp/scene/sparse" --threads 2 >"$tmp/known.log"
grep -q "known-pose mode: 4 of 4 images registered" "$tmp/known.log" || fail "$(cat "$tmp/known.log")"
check_model "$tmp/known" 4

if command -v colmap >/dev/null 2>&1; then
  "$prog" --log-level warn map --images "$tmp/scene/images" --matches "$tmp/matches" \
    --output "$tmp/sfm" --threads 2 >"$tmp/sfm.log"
  grep -q "unknown-pose mode: 4 of 4 images registered" "$tmp/sfm.log" || fail "$(cat "$tmp/sfm.log")"
  check_model "$tmp/sfm" 4
  # PNGs carry no EXIF: the camera starts from the default guess, 1.2 x 320.
  python3 -c 'import json,sys; c=json.load(open(sys.argv[1]))["cameras"]
assert [x["focal_source"] for x in c] == ["default"] and abs(c[0]["focal_px"] - 384) < 1e-9, c' \
    "$tmp/sfm/summary.json" || fail "cameras of $tmp/sfm/summary.json"
  [ -s "$tmp/sfm/logs/colmap.log" ] || fail "COLMAP log not kept"
  # A second run replaces the model in place.
  "$prog" --log-level warn map --images "$tmp/scene/images" --matches "$tmp/matches" \
    --output "$tmp/sfm" --threads 2 --camera-model PINHOLE --camera-params 300,300,160,120 \
    --fix-intrinsics >/dev/null
  check_model "$tmp/sfm" 4
  grep -q '"focal_source": "camera-params"' "$tmp/sfm/summary.json" ||
    fail "$(cat "$tmp/sfm/summary.json")"
else
  echo "map.sh: colmap not installed, unknown-pose mode not checked"
fi

# Bad input.
mkdir -p "$tmp/empty"
expect_error "match directory does not exist" map --images "$tmp/scene/images" \
  --matches "$tmp/no-such-matches" --output "$tmp/bad"
expect_error "no successful pair" map --images "$tmp/scene/images" --matches "$tmp/empty" \
  --output "$tmp/bad"
expect_error "image directory does not exist" map --images "$tmp/no-such-images" \
  --matches "$tmp/matches" --output "$tmp/bad"
expect_error "not a COLMAP model" map --images "$tmp/scene/images" --matches "$tmp/matches" \
  --output "$tmp/bad" --known-poses "$tmp/empty"
expect_error "needs 4" map --images "$tmp/scene/images" --matches "$tmp/matches" \
  --output "$tmp/bad" --camera-model PINHOLE --camera-params 1,2,3
expect_error "--fix-intrinsics needs --camera-params" map --images "$tmp/scene/images" \
  --matches "$tmp/matches" --output "$tmp/bad" --fix-intrinsics
# Matches of another folder.
mkdir -p "$tmp/other"
cp "$tmp/scene/images/view_000.png" "$tmp/other/a.png"
cp "$tmp/scene/images/view_001.png" "$tmp/other/b.png"
expect_error "not in the image folder" map --images "$tmp/other" --matches "$tmp/matches" \
  --output "$tmp/bad"
[ ! -e "$tmp/bad" ] || fail "output written for bad input"
echo "map.sh: ok"
