#!/usr/bin/env bash
# `densesfm import-gt`: a small Strecha folder imports to the expected model
# (text and binary), bad input fails with a one-line message naming the file,
# and every shared data set reproduces its gt-colmap/ model.
# Argument 1: the densesfm program.
set -u
prog="$1"
here="$(cd "$(dirname "$0")" && pwd)"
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
  # Our own errors are one line; CLI11's usage errors add a --help hint.
  if grep -q "densesfm: error" "$scratch/err"; then
    [ "$(wc -l <"$scratch/err")" -eq 1 ] || fail "multi-line error for '$*': $(cat "$scratch/err")"
  fi
}

# A camera at C = (0, 0, -5) with identity camera-to-world rotation.
mkdir -p "$scratch/strecha/gt_dense_cameras"
printf '1000 0 320\n0 1000 240\n0 0 1\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n0 0 -5\n640 480\n' \
  >"$scratch/strecha/gt_dense_cameras/0000.jpg.camera"
run import-gt --format strecha --input "$scratch/strecha" --output "$scratch/m"
grep -q '^1 PINHOLE 640 480 1000 1000 320 240$' "$scratch/m/cameras.txt" ||
  fail "cameras.txt: $(cat "$scratch/m/cameras.txt")"
grep -Eq '^1 1 0 0 0 0 0 5 1 0000.jpg$' "$scratch/m/images.txt" ||
  fail "images.txt: $(cat "$scratch/m/images.txt")"
[ -f "$scratch/m/points3D.txt" ] || fail "points3D.txt missing"
run import-gt --format strecha --input "$scratch/strecha" --output "$scratch/b" --output-type bin
for f in cameras images points3D; do [ -s "$scratch/b/$f.bin" ] || fail "$f.bin missing"; done

# Bad input.
expect_error "required" import-gt --format strecha --input "$scratch/strecha"
expect_error "unknown ground-truth format 'foo'" import-gt --format foo --input "$scratch" --output "$scratch/x"
expect_error "nowhere: no such file or directory" import-gt --format strecha --input "$scratch/nowhere" --output "$scratch/x"
mkdir -p "$scratch/empty"
expect_error "no \*.camera files found" import-gt --format strecha --input "$scratch/empty" --output "$scratch/x"
expect_error "no \*.projmatrix files found" import-gt --format projmatrix --input "$scratch/empty" --output "$scratch/x"
expect_error "no cameras.npz" import-gt --format dtu --input "$scratch/empty" --output "$scratch/x"
expect_error "no transforms.json" import-gt --format nerf --input "$scratch/empty" --output "$scratch/x"
mkdir -p "$scratch/bad"
sed 's/^0 1000 240$/0 1O00 240/' "$scratch/strecha/gt_dense_cameras/0000.jpg.camera" >"$scratch/bad/0000.jpg.camera"
expect_error "0000.jpg.camera:2: '1O00' is not a finite number" import-gt --format strecha --input "$scratch/bad" --output "$scratch/x"
expect_error "--output-type" import-gt --format strecha --input "$scratch/strecha" --output "$scratch/x" --output-type ply
expect_error "--image-size" import-gt --format dtu --input "$scratch/empty" --output "$scratch/x" --image-size 12
[ ! -e "$scratch/x" ] || fail "a failed import left output behind"

# Shared data sets: same names, intrinsics and poses as gt-colmap/.
compare_models() {  # ours expected
  awk -v tol=1e-6 '
    function center(w, x, y, z, t1, t2, t3, c) {
      c[1] = -((1 - 2*(y*y + z*z)) * t1 + 2*(x*y + w*z) * t2 + 2*(x*z - w*y) * t3)
      c[2] = -(2*(x*y - w*z) * t1 + (1 - 2*(x*x + z*z)) * t2 + 2*(y*z + w*x) * t3)
      c[3] = -(2*(x*z + w*y) * t1 + 2*(y*z - w*x) * t2 + (1 - 2*(x*x + y*y)) * t3)
    }
    FNR == 1 { file++ }
    /^#/ || NF == 0 { next }
    file == 1 && NF >= 10 && $10 ~ /\./ { ours[$10] = $0; next }
    file == 2 && NF >= 10 && $10 ~ /\./ {
      n++
      if (!($10 in ours)) { print "missing image " $10; bad = 1; next }
      split(ours[$10], o, " ")
      dot = o[2] * $2 + o[3] * $3 + o[4] * $4 + o[5] * $5
      if (dot < 0) dot = -dot
      # 1 - abs(dot) ~ angle^2 / 8: 1e-12 allows ~3e-6 rad.
      if (1 - dot > 1e-12) { print "rotation differs for " $10; bad = 1 }
      # Camera centres C = -R(q)^T t agree to 1e-6 of the scene extent.
      center(o[2], o[3], o[4], o[5], o[6], o[7], o[8], a)
      center($2, $3, $4, $5, $6, $7, $8, b)
      for (i = 1; i <= 3; i++) {
        d = a[i] - b[i]; if (d < 0) d = -d
        if (d > max_d) { max_d = d; worst = $10 }
        if (n == 1 || b[i] < lo[i]) lo[i] = b[i]
        if (n == 1 || b[i] > hi[i]) hi[i] = b[i]
      }
    }
    END {
      if (n == 0) { print "no images compared"; bad = 1 }
      extent = sqrt((hi[1] - lo[1])^2 + (hi[2] - lo[2])^2 + (hi[3] - lo[3])^2)
      if (max_d > tol * extent) { print "camera centre of " worst " differs by " max_d; bad = 1 }
      exit bad
    }
  ' "$1/images.txt" "$2/images.txt" || return 1
  awk 'FNR == 1 { file++ } /^#/ || NF == 0 { next }
       file == 1 { ours[$1] = $0; next }
       { split(ours[$1], o, " ")
         if (o[2] != $2 || o[3] != $3 || o[4] != $4) { print "camera " $1 " differs"; bad = 1 }
         for (i = 5; i <= 8; i++) { d = o[i] - $i; if (d < 0) d = -d
           if (d > 1e-6 * $i) { print "camera " $1 " param differs"; bad = 1 } } }
       END { exit bad }' "$1/cameras.txt" "$2/cameras.txt"
}

found=0
for entry in strecha-fountain-P11:strecha strecha-Herz-Jesus-P8:strecha \
             middlebury-templeSparseRing:middlebury middlebury-dinoSparseRing:middlebury \
             pavilion-chair:projmatrix; do
  name="${entry%%:*}"; format="${entry##*:}"
  [ -d "$data/$name/gt-colmap" ] || { echo "SKIP: $name not found in $data"; continue; }
  found=$((found + 1))
  run import-gt --format "$format" --input "$data/$name" --output "$scratch/$name"
  compare_models "$scratch/$name" "$data/$name/gt-colmap" || fail "$name differs from gt-colmap"
  echo "ok: $name"
done
echo "import_gt: all checks passed ($found shared data sets)"
