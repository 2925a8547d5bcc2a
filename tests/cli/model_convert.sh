#!/usr/bin/env bash
# `densesfm model-convert`: text <-> binary <-> text reproduces the files,
# binary -> binary is byte-identical, PLY output has the points, and bad
# arguments fail with a clear message. Argument 1: the densesfm program.
set -u
prog="$1"
here="$(cd "$(dirname "$0")" && pwd)"
model="$here/../data/io/small-model"
data="${DENSESFM_SHARED_DATA:-$here/../../../shared/data}"
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }
run() { "$prog" "$@" >"$scratch/out" 2>"$scratch/err" || fail "$*: $(cat "$scratch/err")"; }

# Runs the program expecting failure whose stderr contains $1.
expect_error() {
  local pattern="$1"; shift
  if "$prog" "$@" >"$scratch/out" 2>"$scratch/err"; then
    fail "expected failure: $*"
  fi
  grep -q -- "$pattern" "$scratch/err" "$scratch/out" ||
    fail "message for '$*' lacks '$pattern': $(cat "$scratch/err")"
}

run model-convert --input "$model" --output "$scratch/txt1" --output-type txt
grep -q "2 cameras, 2 images, 2 points" "$scratch/out" || fail "summary: $(cat "$scratch/out")"
run model-convert --input "$scratch/txt1" --output "$scratch/bin1" --output-type bin
run model-convert --input "$scratch/bin1" --output "$scratch/bin2" --output-type bin
run model-convert --input "$scratch/bin2" --output "$scratch/txt2" --output-type txt
for f in cameras images points3D; do
  cmp -s "$scratch/bin1/$f.bin" "$scratch/bin2/$f.bin" || fail "$f.bin differs after bin -> bin"
  cmp -s "$scratch/txt1/$f.txt" "$scratch/txt2/$f.txt" || fail "$f.txt differs after txt -> bin -> txt"
done
# Record order of the input survives (point 11 was written first).
grep -v '^#' "$scratch/txt2/points3D.txt" | head -1 | grep -q '^11 0 0 5 255 128 0 0.5' ||
  fail "points3D order or values changed: $(cat "$scratch/txt2/points3D.txt")"

run model-convert --input "$scratch/bin1" --output "$scratch/sub/points.ply" --output-type ply
head -c 200 "$scratch/sub/points.ply" | grep -q "element vertex 2" || fail "PLY header"
run model-convert --input "$model" --output "$scratch/points.ply" --output-type ply --ply-ascii
grep -q "^0 0 5 255 128 0$" "$scratch/points.ply" || fail "ASCII PLY: $(cat "$scratch/points.ply")"

if command -v colmap >/dev/null 2>&1; then
  colmap model_analyzer --path "$scratch/bin1" >"$scratch/colmap.log" 2>&1 ||
    fail "colmap model_analyzer rejected our binary model: $(cat "$scratch/colmap.log")"
fi

expect_error "does not exist" model-convert --input "$scratch/nope" --output "$scratch/x" --output-type txt
mkdir "$scratch/empty"
expect_error "no COLMAP model" model-convert --input "$scratch/empty" --output "$scratch/x" --output-type bin
expect_error "output-type" model-convert --input "$model" --output "$scratch/x" --output-type nvm
expect_error "required" model-convert --input "$model"
cp -r "$model" "$scratch/broken"
printf '1 FOO 10 10 1\n' >"$scratch/broken/cameras.txt"
expect_error "cameras.txt:1: unknown camera model 'FOO'" \
  model-convert --input "$scratch/broken" --output "$scratch/x" --output-type bin
[ ! -e "$scratch/x" ] || fail "a failed conversion left output behind"

gt="$data/strecha-fountain-P11/gt-colmap"
if [ ! -d "$gt" ]; then
  echo "SKIP: shared data set strecha-fountain-P11 not found at $gt"
  exit 0
fi
run model-convert --input "$gt" --output "$scratch/gt-bin" --output-type bin
run model-convert --input "$scratch/gt-bin" --output "$scratch/gt-txt" --output-type txt
grep -q "11 images" "$scratch/out" || fail "fountain summary: $(cat "$scratch/out")"
run model-convert --input "$scratch/gt-txt" --output "$scratch/gt-bin2" --output-type bin
for f in cameras images points3D; do
  cmp -s "$scratch/gt-bin/$f.bin" "$scratch/gt-bin2/$f.bin" || fail "fountain $f.bin not stable"
done
echo "PASS"
