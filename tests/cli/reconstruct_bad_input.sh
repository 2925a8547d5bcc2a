#!/usr/bin/env bash
# `densesfm reconstruct` on bad input: each error case fails with exit
# code 1 and a one-line message naming the problem, before anything is written;
# folders holding unrelated files are refused and left untouched. Then one run on
# a folder mixing non-image, corrupt and duplicate files, a non-ASCII name with a
# space, a sub-folder of another image size and an EXIF-rotated JPEG: the bad files
# are skipped with one warning each, every good image is registered with its GT
# relative rotation, one camera per folder and size, nothing written outside --output.
# Argument 1 is the densesfm program.
set -euo pipefail
prog="$(cd "$(dirname "$1")" && pwd)/$(basename "$1")"
images_py="$(cd "$(dirname "$0")" && pwd)/bad_images.py"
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
expect_error "invalid gaussian trainer option: .* (options from .* and the command line)" --images scene/images --output out7 --config \
  <(echo '{"gaussians": {"resolution_scale": 3}}')
expect_error "--camera-params 'a,b': expected comma-separated numbers" --images scene/images \
  --output out8 --camera-params a,b
# A model that is not readable, or does not name these photos, fails before matching.
mkdir garbled
printf 'garbage\n' >garbled/cameras.txt
: >garbled/images.txt
: >garbled/points3D.txt
expect_error "garbled/cameras.txt:1: expected CAMERA_ID" --images scene/images --output out9 \
  --known-poses garbled
mkdir renamed
cp scene/images/view_000.png renamed/other_000.png
cp scene/images/view_001.png renamed/other_001.png
expect_error "scene/sparse: only 0 of its 2 images are among the 2 photos of renamed" \
  --images renamed --output out10 --known-poses scene/sparse
# Usage errors are one line and exit 1 too (not the parser's own codes).
expect_error "seed" --images scene/images --output out11 --seed -1
expect_error "could not be converted\|Could not convert" --images scene/images --output out12 \
  --max-image-size abc
expect_error "not expected: --bogus" --images scene/images --output out13 --bogus
# Unknown poses and no given intrinsics: --fix-intrinsics has nothing to hold.
expect_error "--fix-intrinsics needs --camera-params (or --known-poses)" --images scene/images \
  --output out14 --fix-intrinsics
for d in out1 out2 out3 out4 out5 out6 out7 out8 out9 out10 out11 out12 out13 out14 \
  scene/images/out; do
  [ -e "$d" ] && fail "$d was created by a failed run"
done

# An existing folder with unrelated files is refused and left as it was.
mkdir thesis
echo "chapter 1" >thesis/draft.tex
expect_error "is not a densesfm output (it holds 'draft.tex')" --images scene/images \
  --output thesis
[ "$(ls -A thesis)" = "draft.tex" ] || fail "refused folder was modified: $(ls -A thesis)"
[ "$(ls -A "$tmp" | sort | tr '\n' ' ')" = "empty err garbled mixed one out renamed scene thesis " ] ||
  fail "files written outside --output: $(ls -A "$tmp")"

# The mixed folder. GT poses do not depend on the image size, so big/ holds view 1
# of the same orbit at 400x300 (another camera).
synth() { "$prog" synth --num-images 4 --orbit-arc 50 --supersampling 1 --num-gt-points 0 \
  --seed 4 "$@" >/dev/null 2>&1; }
synth --output s4 --width 320 --height 240
synth --output b4 --width 400 --height 300
mkdir -p mix/big
cp s4/images/view_000.png s4/images/view_002.png mix/
cp s4/images/view_001.png "mix/vüe 001.png"
cp s4/images/view_002.png mix/copy_of_002.png
cp b4/images/view_001.png mix/big/
python3 "$images_py" rot90exif s4/images/view_003.png mix/view_003.jpg
# A JPEG cut short: libjpeg would decode it, grey where the data is missing.
head -c "$(( $(stat -c %s mix/view_003.jpg) * 3 / 4 ))" mix/view_003.jpg >mix/view_cut.jpg
echo "notes" >mix/notes.txt
printf 'garbage' >mix/broken.jpg
(cd mix && find . -type f | sort >../mix-before.txt)
before="$(ls -A | sort | tr '\n' ' ')"
"$prog" reconstruct --images mix --output recon --threads 2 --seed 3 --refine-iterations 0 \
  --skip-extension >out 2>err || fail "mixed folder: $(cat err)"
for w in "broken.jpg: JPEG not a JPEG stream (no start-of-image marker), skipped" \
  "notes.txt: not an image file, skipped" \
  "copy_of_002.png: identical to view_002.png, skipped as a duplicate" \
  "view_cut.jpg: JPEG truncated: ends inside compressed data, skipped"; do
  [ "$(grep -c "warning $w" err)" -eq 1 ] || fail "not one warning '$w': $(cat err)"
done
grep -q "^registered 5 of 5 images" out || fail "not all registered: $(cat out err)"
[ "$(ls -A | grep -vx recon | sort | tr '\n' ' ')" = "$before" ] ||
  fail "files written outside --output: $(ls -A)"
(cd mix && find . -type f | sort | cmp -s - ../mix-before.txt) || fail "image folder modified"
# COLMAP's text format cannot hold 'vüe 001.png': no sparse-txt/, a warning instead.
[ "$(ls recon | tr '\n' ' ')" = "logs points.ply report.html sparse stages summary.json " ] ||
  fail "output holds: $(ls recon)"
grep -q "warning sparse-txt not written: .* such as 'vüe 001.png'" err || fail "no sparse-txt warning"
# Relative rotation to view_000.png against GT, in degrees, per image, from the
# binary model (COLMAP images.bin layout) and the GT text model.
python3 - recon/sparse/images.bin s4/sparse/images.txt recon/sparse/cameras.bin >angles.txt <<'PY'
import math, struct, sys
def poses(path):
    if path.endswith(".txt"):
        lines = [l.rstrip("\n") for l in open(path, encoding="utf-8") if not l.startswith("#")]
        return {f[9]: [float(v) for v in f[1:5]] for f in (l.split(" ", 9) for l in lines[0::2])}
    data, out = open(path, "rb").read(), {}
    (n,), pos = struct.unpack_from("<Q", data), 8
    for _ in range(n):
        q = struct.unpack_from("<4d", data, pos + 4)
        pos += 4 + 56 + 4
        end = data.index(b"\0", pos)
        name, pos = data[pos:end].decode("utf-8"), end + 1
        (m,) = struct.unpack_from("<Q", data, pos)
        pos += 8 + 24 * m
        out[name] = list(q)
    return out
def camera_sizes(path):
    data, sizes = open(path, "rb").read(), []
    (n,), pos = struct.unpack_from("<Q", data), 8
    params = {0: 3, 1: 4, 2: 4, 3: 5, 4: 8}  # SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV
    for _ in range(n):
        _, model, w, h = struct.unpack_from("<iiQQ", data, pos)
        sizes.append(f"{w}x{h}")
        pos += 24 + 8 * params[model]
    return sorted(sizes)
print("cameras\t" + " ".join(camera_sizes(sys.argv[3])))
def relative(p, name):
    (w1, x1, y1, z1), (w2, x2, y2, z2) = p[name], p["view_000.png"]
    x2, y2, z2 = -x2, -y2, -z2  # q_name * conj(q_view_000)
    return [w1*w2 - x1*x2 - y1*y2 - z1*z2, w1*x2 + x1*w2 + y1*z2 - z1*y2,
            w1*y2 - x1*z2 + y1*w2 + z1*x2, w1*z2 + x1*y2 - y1*x2 + z1*w2]
est, gt = poses(sys.argv[1]), poses(sys.argv[2])
for name, gt_name in [("vüe 001.png", "view_001.png"), ("big/view_001.png", "view_001.png"),
                      ("view_002.png", "view_002.png"), ("view_003.jpg", "view_003.png")]:
    dot = abs(sum(a * b for a, b in zip(relative(est, name), relative(gt, gt_name))))
    print(f"{name}\t{math.degrees(2 * math.acos(min(1.0, dot))):.2f}")
PY
# One camera per (folder, size); the EXIF image counts as 320x240, as displayed.
grep -qx "$(printf 'cameras\t320x240 400x300')" angles.txt || fail "cameras: $(cat angles.txt)"
# Unknown focal length, no refinement: a few degrees; a 90 degree mistake is far off.
awk -F '\t' '$1 != "view_003.jpg" && $1 != "cameras" && $2 > 10 {bad = 1} END {exit bad}' angles.txt ||
  fail "wrong relative rotations: $(cat angles.txt)"
# The EXIF JPEG's matches are in its displayed frame, like its camera, so its
# pose is right (it was off by about 90 degrees when the matcher ignored EXIF).
awk -F '\t' '$1 == "view_003.jpg" && $2 > 10 {bad = 1} END {exit bad}' angles.txt ||
  fail "view_003.jpg pose ignores EXIF orientation: $(grep jpg angles.txt)"
echo "reconstruct_bad_input.sh: ok"
