#!/usr/bin/env bash
# Determinism checks: same seed => same bytes.
#   scripts/check-determinism.sh PROGRAM [--reconstruct]
# 1. `densesfm synth` twice with one seed (and with 1 vs 2 OpenMP threads): every
#    output file must be byte-identical.
# 2. With --reconstruct: `densesfm reconstruct` on a small synthetic scene, twice with
#    --threads 1 and once with --threads 2; the binary model (sparse/*.bin) and
#    points.ply must be byte-identical. summary.json, logs/ and report.html hold
#    timings and are not compared.
set -euo pipefail
prog="$(realpath "$1")"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
fail() { echo "check-determinism.sh: $*" >&2; exit 1; }

synth() {  # synth OUTPUT THREADS
  OMP_NUM_THREADS="$2" "$prog" synth --output "$1" --num-images 4 --width 96 --height 72 \
    --focal-length 90 --num-gt-points 500 --noise 3 --seed 11 >/dev/null
}
synth "$tmp/s1" 1
synth "$tmp/s2" 1
synth "$tmp/s3" 2
diff -r "$tmp/s1" "$tmp/s2" >/dev/null || fail "synth: two runs with one seed differ"
diff -r "$tmp/s1" "$tmp/s3" >/dev/null || fail "synth: 1 and 2 threads differ"
echo "synth: identical ($(find "$tmp/s1" -type f | wc -l) files)"

if [ "${2:-}" = "--reconstruct" ]; then
  OMP_NUM_THREADS=2 "$prog" synth --output "$tmp/scene" --num-images 5 --width 160 --height 120 \
    --focal-length 150 --num-gt-points 500 --seed 3 >/dev/null
  run() {  # run OUTPUT THREADS
    "$prog" reconstruct --images "$tmp/scene/images" --output "$1" --threads "$2" --seed 1 \
      >"$1.log" 2>&1 || { cat "$1.log" >&2; fail "reconstruct --threads $2 failed"; }
  }
  run "$tmp/r1" 1
  run "$tmp/r2" 1
  run "$tmp/r3" 2
  for f in sparse/cameras.bin sparse/images.bin sparse/points3D.bin points.ply; do
    [ -s "$tmp/r1/$f" ] || fail "reconstruct: missing $f"
    cmp -s "$tmp/r1/$f" "$tmp/r2/$f" || fail "reconstruct: $f differs between two 1-thread runs"
    cmp -s "$tmp/r1/$f" "$tmp/r3/$f" || fail "reconstruct: $f differs between 1 and 2 threads"
  done
  echo "reconstruct: identical binary model and points.ply with 1 and 2 threads"
fi
