#!/usr/bin/env bash
# `densesfm match` on bad input: corrupt, truncated and empty files,
# grayscale / RGBA / 16-bit copies, an image of another size, an image of another
# scene (no overlap), an all-black image and an EXIF-rotated JPEG, each paired with
# one good image. Bad images give a warning naming the image, their pair is stored
# as failed, the run exits 0; usage errors exit 1 with one line naming the file.
# Argument 1 is the densesfm program.
set -euo pipefail
prog="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
images_py="$(cd "$(dirname "$0")" && pwd)/bad_images.py"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
fail() { echo "match_bad_input.sh: $*" >&2; exit 1; }
cd "$tmp"

# Runs the program expecting exit code 1 with exactly one line, holding $1.
expect_error() {
  local pattern="$1"; shift
  set +e
  "$prog" "$@" >out 2>err
  local code=$?
  set -e
  [ "$code" -eq 1 ] || fail "expected exit 1 from '$*', got $code: $(cat err)"
  [ "$(wc -l <err)" -eq 1 ] || fail "not one line from '$*': $(cat err)"
  grep -q -- "densesfm: error: $pattern" err || fail "message for '$*' lacks '$pattern': $(cat err)"
}
# Match lines of the pair (view_000.png, $1) in matches.txt, without the header.
pair_lines() { awk -v b="$1" 'NF == 3 {f = $1 == "view_000.png" && $2 == b; next} f' matches.txt; }

synth() { "$prog" synth --supersampling 1 --num-gt-points 0 --orbit-arc 20 "$@" >/dev/null 2>&1; }
synth --output scene --num-images 2 --width 320 --height 240
synth --output other --num-images 1 --width 320 --height 240 --seed 7
synth --output big --num-images 2 --width 400 --height 300
mkdir im
cp scene/images/view_000.png scene/images/view_001.png im/
cp other/images/view_000.png im/other_scene.png
cp big/images/view_001.png im/big.png
for kind in gray rgba rgb16 black truncated; do
  python3 "$images_py" "$kind" scene/images/view_001.png "im/$kind.png"
done
python3 "$images_py" rot90exif scene/images/view_001.png im/exif.jpg
printf 'garbage' >im/garbage.png
: >im/empty.jpg
# A JPEG cut short, which libjpeg would decode with grey filler.
head -c "$(( $(stat -c %s im/exif.jpg) * 3 / 4 ))" im/exif.jpg >im/cut.jpg
cases="view_001.png gray.png rgba.png rgb16.png big.png exif.jpg black.png other_scene.png
  truncated.png garbage.png empty.jpg cut.jpg"
for c in $cases; do echo "view_000.png $c"; done >pairs.txt
touch out err
before="$(ls -A | sort | tr '\n' ' ')"

"$prog" --log-level debug match --images im --output store --pairs pairs.txt --threads 2 \
  >out 2>err || fail "match failed: $(cat err)"
grep -q "^12 pairs: 6 matched, 0 already stored, 6 failed; [0-9]* matches$" out ||
  fail "summary: $(cat out)"
for warning in "truncated.png: missing, unreadable or corrupt image" \
  "garbage.png: missing, unreadable or corrupt image" \
  "empty.jpg: JPEG not a JPEG stream (no start-of-image marker)" \
  "cut.jpg: JPEG truncated: ends inside compressed data"; do
  grep -q "warning im/$warning; its pairs are skipped" err || fail "no warning '$warning': $(cat err)"
done
for c in truncated.png garbage.png empty.jpg cut.jpg; do
  grep -q "debug view_000.png - $c: pair failed: image '$c' could not be read" err ||
    fail "pair with $c not failed: $(cat err)"
done
grep -q "debug view_000.png - black.png: pair failed: only 0 SIFT matches" err ||
  fail "black image: $(cat err)"
grep -q "debug view_000.png - other_scene.png: pair failed: " err || fail "no overlap: $(cat err)"
# One summary line counts the failures by reason (names masked, number ranges).
grep -q "info matching: 6 of 12 pairs failed (4: image '...' could not be read; .*only [0-9-]* SIFT matches (need 30)" err ||
  fail "no failure summary: $(cat err)"
grep -q "warning.*pair failed" err && fail "failed pairs printed as warnings: $(cat err)"
# Exactly one file per pair (failures included, so they are not retried), no temporaries.
[ "$(ls -A store | wc -l)" -eq 12 ] || fail "store holds: $(ls -A store)"
[ "$(ls store | grep -c '\.dsfm-matches$')" -eq 12 ] || fail "store holds: $(ls -A store)"
grep -q -a "pair failed: image 'garbage.png' could not be read" store/view_000.png__garbage.png.* ||
  fail "failure reason not stored"
[ "$(ls -A | grep -vx store | sort | tr "\n" " ")" = "$before" ] ||
  fail "files written outside --output: $(ls -A)"

"$prog" export-matches --matches store --output matches.txt
for c in black.png other_scene.png truncated.png garbage.png empty.jpg cut.jpg; do
  grep -qx "view_000.png $c 0" matches.txt || fail "$c: $(grep "$c" matches.txt)"
done
# RGBA (opaque) and 16-bit (v * 257) decode to exactly the 8-bit colour image, so
# their matches are the colour image's: same pixels in A, positions in B within
# 0.01 px (each pair's robust geometry draws its own random samples, which moves
# sub-pixel positions in the 5th digit).
pair_lines view_001.png >colour.txt
[ -s colour.txt ] || fail "no matches for the good pair"
n="$(wc -l <colour.txt)"
for c in rgba.png rgb16.png; do
  pair_lines "$c" >"$c.txt"
  [ "$(wc -l <"$c.txt")" -eq "$n" ] || fail "$c: $(wc -l <"$c.txt") matches, colour image $n"
  paste -d ' ' colour.txt "$c.txt" |
    awk 'function d(a, b) { return a > b ? a - b : b - a }
         $1 != $6 || $2 != $7 || d($3, $8) > 0.01 || d($4, $9) > 0.01 || d($5, $10) > 0.01 {bad = 1}
         END {exit bad}' || fail "$c matches differ from the colour image's"
done
# Grayscale loses colour but not structure: within 15 % of the colour count.
g="$(pair_lines gray.png | wc -l)"
[ "$g" -ge $((n * 85 / 100)) ] && [ "$g" -le $((n * 115 / 100)) ] || fail "gray: $g vs $n"
# Coordinates are in pixels of each original image, whatever its size.
pair_lines big.png |
  awk 'NF != 5 || $1 < 0 || $1 > 320 || $2 < 0 || $2 > 240 || $3 < 0 || $3 > 400 || $4 < 0 ||
       $4 > 300 {bad = 1} END {exit bad || NR < 500}' || fail "big.png matches out of range"
# The EXIF-rotated JPEG is matched in its displayed 320x240 frame, as the image
# listing sees it (not in the stored 240x320 one).
if ! pair_lines exif.jpg |
  awk '$3 > 320 || $4 > 240 {bad = 1} END {exit bad || NR < 500}'; then
  fail "exif.jpg matched without its EXIF orientation"
fi

# A second run recomputes nothing; a corrupt stored pair is named when read.
"$prog" match --images im --output store --pairs pairs.txt --threads 2 >out 2>err
grep -q "^12 pairs: 0 matched, 12 already stored, 0 failed; 0 matches$" out || fail "rerun: $(cat out)"
f="$(ls store/view_000.png__view_001.png.*)"
head -c 50 "$f" >cut && mv cut "$f"
expect_error "$f: truncated match file" export-matches --matches store --output x.txt
[ -e x.txt ] && fail "export wrote a file after failing"

mkdir one thesis
cp scene/images/view_000.png one/
echo "chapter 1" >thesis/draft.tex
printf 'view_000.png view_001.png\nview_000.png nope.png\n' >unknown.txt
printf '# comment\nview_000.png view_001.png extra\n' >fields.txt
echo "not a folder" >file
echo "view_000.png view_001.png" >one_pair.txt
expect_error "missing: image directory does not exist" match --images missing --output o1
expect_error "one: need at least two images, found 1" match --images one --output o2
expect_error "unknown.txt:2: unknown image 'nope.png'" match --images im --output o3 \
  --pairs unknown.txt
expect_error "fields.txt:2: expected 'NAME_A NAME_B', got 3 fields" match --images im \
  --output o4 --pairs fields.txt
expect_error "file: cannot create directory" match --images im --output file --pairs one_pair.txt
for d in o1 o2 o3 o4; do [ -e "$d" ] && fail "$d was created by a failed run"; done
# A folder with unrelated files: matches are added next to them, the files stay.
"$prog" match --images im --output thesis --pairs one_pair.txt >/dev/null 2>&1
[ "$(cat thesis/draft.tex)" = "chapter 1" ] && [ "$(ls thesis | wc -l)" -eq 2 ] ||
  fail "thesis: $(ls -A thesis)"
echo "match_bad_input.sh: ok"
