#!/usr/bin/env bash
# End-to-end check of `densesfm synth`: writes the documented layout and
# rejects bad options with exit code 1. Argument 1 is the densesfm program.
set -euo pipefail
prog="$1"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

fail() { echo "synth.sh: $*" >&2; exit 1; }

"$prog" synth --output "$tmp/scene" --num-images 3 --width 64 --height 48 \
  --focal-length 60 --num-gt-points 200 --noise 2 --seed 5 --path forward
for f in images/view_000.png images/view_002.png depth/view_000.png.bin depth/view_002.png.bin \
         sparse/cameras.txt sparse/images.txt sparse/points3D.txt gt-points.ply; do
  [ -s "$tmp/scene/$f" ] || fail "missing or empty $f"
done
[ ! -e "$tmp/scene/images/view_003.png" ] || fail "unexpected fourth view"
# COLMAP depth-map header, then 64*48 float32 values.
[ "$(head -c 7 "$tmp/scene/depth/view_000.png.bin")" = "64&48&1" ] || fail "bad depth header"
[ "$(stat -c %s "$tmp/scene/depth/view_000.png.bin")" -eq $((8 + 64 * 48 * 4)) ] ||
  fail "bad depth size"
grep -q "PINHOLE 64 48" "$tmp/scene/sparse/cameras.txt" || fail "camera not written"
grep -q "view_001.png" "$tmp/scene/sparse/images.txt" || fail "image not written"
head -c 3 "$tmp/scene/gt-points.ply" | grep -q ply || fail "bad PLY"

# Same seed, same bytes.
"$prog" synth --output "$tmp/again" --num-images 3 --width 64 --height 48 \
  --focal-length 60 --num-gt-points 200 --noise 2 --seed 5 --path forward
cmp -s "$tmp/scene/images/view_001.png" "$tmp/again/images/view_001.png" || fail "not deterministic"

"$prog" synth --output "$tmp/plain" --num-images 2 --width 32 --height 24 --focal-length 30 \
  --no-occluder --texture-contrast 0.04 --num-gt-points 0
[ -s "$tmp/plain/images/view_001.png" ] || fail "missing view in plain scene"

# Bad options: one-line error, exit code 1, nothing written.
set +e
"$prog" synth --output "$tmp/bad" --width 0 2>"$tmp/err"
code=$?
set -e
[ "$code" -eq 1 ] || fail "bad width exited with $code"
grep -q "invalid synth option" "$tmp/err" || fail "unexpected message: $(cat "$tmp/err")"
[ ! -e "$tmp/bad" ] || fail "output written for bad options"
echo "synth.sh: ok"
