#!/usr/bin/env bash
# `densesfm reconstruct` on bad input: each case fails with exit code 1 and a
# one-line message naming the problem, before anything is written; folders
# holding unrelated files are refused and left untouched.
# Argument 1 is the densesfm program.
set -euo pipefail
prog="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
fail() { echo "reconstruct_bad_input.sh: $*" >&2; exit 1; }
cd "$tmp"

# Runs the program expecting exit code 1 with $1 in a one-line message.
expect_error() {
  local pattern="$1"; shift
  set +e
  "$prog" reconstruct "$@" >out 2>err
  local code=$?
  set -e
  [ "$code" -eq 1 ] || fail "expected exit 1 from '$*', got $code: $(cat err)"
  grep -q -- "$pattern" err || fail "message for '$*' lacks '$pattern': $(cat err)"
  [ "$(grep -c 'error' err)" -eq 1 ] || fail "not one error line: $(cat err)"
}

"$prog" synth --output scene --num-images 2 --width 64 --height 48 --supersampling 1 \
  --num-gt-points 0 >/dev/null 2>&1
mkdir empty one mixed
cp scene/images/view_000.png one/
cp scene/images/view_000.png mixed/
echo "notes" >mixed/notes.txt
printf 'garbage' >mixed/broken.jpg

expect_error "missing: image folder does not exist" --images missing --output out1
expect_error "found 0 usable image(s), need at least 2" --images empty --output out2
expect_error "found 1 usable image(s), need at least 2" --images one --output out3
# Non-image and corrupt files are skipped; what is left is still too little.
expect_error "found 1 usable image(s)" --images mixed --output out4
expect_error "needs --images and --output" --images scene/images
expect_error "must not be inside the image folder" --images scene/images \
  --output scene/images/out
expect_error "not a COLMAP model" --images scene/images --output out5 --known-poses empty
expect_error "known-pose model does not exist" --images scene/images --output out6 \
  --known-poses nowhere
expect_error "invalid gaussian trainer option" --images scene/images --output out7 --config \
  <(echo '{"gaussians": {"resolution_scale": 3}}')
expect_error "--camera-params 'a,b': expected comma-separated numbers" --images scene/images \
  --output out8 --camera-params a,b
for d in out1 out2 out3 out4 out5 out6 out7 out8 scene/images/out; do
  [ -e "$d" ] && fail "$d was created by a failed run"
done

# An existing folder with unrelated files is refused and left as it was.
mkdir thesis
echo "chapter 1" >thesis/draft.tex
expect_error "is not a densesfm output (it holds 'draft.tex')" --images scene/images \
  --output thesis
[ "$(ls -A thesis)" = "draft.tex" ] || fail "refused folder was modified: $(ls -A thesis)"
[ "$(ls -A "$tmp" | sort | tr '\n' ' ')" = "empty err mixed one out scene thesis " ] ||
  fail "files written outside --output: $(ls -A "$tmp")"
echo "reconstruct_bad_input.sh: ok"
