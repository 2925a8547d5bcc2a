#!/usr/bin/env bash
# `densesfm extend` end to end on a tiny synthetic scene: synth -> match ->
# map --known-poses gives pairwise tracks, extend must keep the model valid and
# lengthen the tracks; bad input fails with a one-line message and exit 1.
# Argument 1 is the densesfm program.
set -euo pipefail
prog="$1"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
fail() { echo "extend.sh: $*" >&2; exit 1; }

expect_error() {  # pattern, args...
  local pattern="$1"; shift
  set +e
  "$prog" "$@" >"$tmp/out" 2>"$tmp/err"
  local code=$?
  set -e
  [ "$code" -eq 1 ] || fail "expected exit 1 from '$*', got $code: $(cat "$tmp/err")"
  [ "$(wc -l <"$tmp/err")" -eq 1 ] || fail "not a one-line message: $(cat "$tmp/err")"
  grep -q -- "$pattern" "$tmp/err" || fail "message for '$*' lacks '$pattern': $(cat "$tmp/err")"
}

"$prog" synth --output "$tmp/scene" --num-images 4 --width 320 --height 240 \
  --orbit-arc 40 --supersampling 1 --num-gt-points 0 --seed 2 >/dev/null 2>&1
"$prog" --log-level warn match --images "$tmp/scene/images" --output "$tmp/matches" \
  --threads 2 >/dev/null
"$prog" --log-level warn map --images "$tmp/scene/images" --matches "$tmp/matches" \
  --output "$tmp/sfm" --known-poses "$tmp/scene/sparse" --threads 2 >/dev/null

"$prog" extend --images "$tmp/scene/images" --model "$tmp/sfm" --output "$tmp/ext" \
  --iterations 40 --train-scale 0.5 --threads 2 --seed 1 --gaussians-ply "$tmp/g.ply" \
  >"$tmp/extend.log" 2>"$tmp/extend.err" || fail "extend failed: $(cat "$tmp/extend.err")"
grep -q "mean track length" "$tmp/extend.log" || fail "no report: $(cat "$tmp/extend.log")"
grep -q "histogram after" "$tmp/extend.log" || fail "no histogram: $(cat "$tmp/extend.log")"
for f in cameras.bin images.bin points3D.bin extend.json; do
  [ -s "$tmp/ext/$f" ] || fail "missing $f"
done
ls -d "$tmp"/ext.tmp-* >/dev/null 2>&1 && fail "temporary folder left behind"
head -c 3 "$tmp/g.ply" | grep -q ply || fail "bad Gaussian PLY"
grep -q "property float rot_3" "$tmp/g.ply" || fail "PLY lacks 3DGS properties"

# Read the written model back (validated on reading) and recompute the mean
# track length from the text export, independently of the report.
"$prog" model-convert --input "$tmp/sfm" --output "$tmp/sfm_txt" --output-type txt >/dev/null
"$prog" model-convert --input "$tmp/ext" --output "$tmp/ext_txt" --output-type txt >/dev/null
mean_track() {
  python3 -c '
import sys
n = obs = 0
for line in open(sys.argv[1]):
    if line.startswith("#") or not line.strip(): continue
    n += 1; obs += (len(line.split()) - 8) // 2
print(obs / n)' "$1/points3D.txt"
}
before="$(mean_track "$tmp/sfm_txt")"
after="$(mean_track "$tmp/ext_txt")"
python3 -c "import sys; sys.exit(0 if $after > $before + 0.1 else 1)" ||
  fail "mean track length $before -> $after"
grep -q "\"mean_track_length_after\"" "$tmp/ext/extend.json" || fail "extend.json incomplete"
[ "$(grep -c '^[0-9]' "$tmp/sfm_txt/points3D.txt")" -eq "$(grep -c '^[0-9]' "$tmp/ext_txt/points3D.txt")" ] ||
  fail "number of points changed"

# Bad input.
mkdir "$tmp/few"
cp "$tmp/scene/images/view_000.png" "$tmp/few/"
expect_error "view_001.png: missing or unreadable image" extend --images "$tmp/few" \
  --model "$tmp/sfm" --output "$tmp/bad" --iterations 2
printf 'not a png' >"$tmp/few/view_001.png"
expect_error "view_001.png: missing or unreadable image" extend --images "$tmp/few" \
  --model "$tmp/sfm" --output "$tmp/bad" --iterations 2
expect_error "not a COLMAP model" extend --images "$tmp/scene/images" --model "$tmp/few" \
  --output "$tmp/bad" --iterations 2
expect_error "train-scale\|resolution_scale\|gaussian trainer" extend --images "$tmp/scene/images" \
  --model "$tmp/sfm" --output "$tmp/bad" --train-scale 2
[ ! -e "$tmp/bad" ] || fail "output written for bad input"
echo "extend.sh: $before -> $after; ok"
