#!/usr/bin/env bash
# `densesfm refine` end to end on a tiny synthetic scene (synth -> match ->
# map --known-poses -> refine --known-poses), plus bad input that must fail
# with a one-line message and exit code 1. Argument 1 is the densesfm program.
set -euo pipefail
prog="$1"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
fail() { echo "refine.sh: $*" >&2; exit 1; }

expect_error() {
  local pattern="$1"; shift
  set +e
  "$prog" "$@" >"$tmp/out" 2>"$tmp/err"
  local code=$?
  set -e
  [ "$code" -eq 1 ] || fail "expected exit 1 from '$*', got $code: $(cat "$tmp/err")"
  [ "$(wc -l <"$tmp/err")" -eq 1 ] || fail "expected one line from '$*': $(cat "$tmp/err")"
  grep -q -- "$pattern" "$tmp/err" || fail "message for '$*' lacks '$pattern': $(cat "$tmp/err")"
}

"$prog" synth --output "$tmp/scene" --num-images 4 --width 320 --height 240 \
  --orbit-arc 20 --supersampling 1 --num-gt-points 0 --seed 3 >/dev/null 2>&1
"$prog" --log-level warn match --images "$tmp/scene/images" --output "$tmp/matches" \
  --threads 2 >/dev/null 2>&1
"$prog" --log-level warn map --images "$tmp/scene/images" --matches "$tmp/matches" \
  --output "$tmp/initial" --known-poses "$tmp/scene/sparse" --threads 2 >/dev/null

"$prog" --log-level warn refine --images "$tmp/scene/images" --model "$tmp/initial" \
  --output "$tmp/refined" --known-poses --iterations 2 --threads 2 >"$tmp/refine.log" 2>&1 ||
  fail "refine failed: $(cat "$tmp/refine.log")"
for f in cameras.bin images.bin points3D.bin refine_summary.json; do
  [ -s "$tmp/refined/$f" ] || fail "missing $f"
done
grep -q "^before: " "$tmp/refine.log" || fail "no initial statistics: $(cat "$tmp/refine.log")"
grep -q "^iteration 1: ray refinement: .*mean reprojection error" "$tmp/refine.log" ||
  fail "no iteration 1 statistics: $(cat "$tmp/refine.log")"
grep -q "^iteration 2: " "$tmp/refine.log" || fail "no iteration 2 statistics"
ls "$tmp/refined"/*.tmp* >/dev/null 2>&1 && fail "temporary files left in the output"

# The known-pose model of exact synthetic images already fits its 2-view
# tracks to ~0.05 px, so the check is that refinement keeps it sub-pixel and
# keeps most points; the known poses come back unchanged (AUC@1 100 %).
python3 - "$tmp/refined/refine_summary.json" <<'PY' || fail "$(cat "$tmp/refined/refine_summary.json")"
import json, sys
s = json.load(open(sys.argv[1]))
before = s["before"]
after = s["iterations"][-1]["model"]
assert s["known_poses"] and len(s["iterations"]) == 2
assert before["num_points"] > 50, before
assert after["mean_reprojection_error"] < 0.5, (before, after)
assert all(it["ray_refinement"]["tracks"] > 0 and it["ray_refinement"]["refined"] > 0
           for it in s["iterations"]), s["iterations"]
assert after["num_points"] > 0.8 * before["num_points"], (before, after)
PY
# The paper's kernelized matcher: a progress bar and its own statistics.
"$prog" --log-level warn refine --images "$tmp/scene/images" --model "$tmp/initial" \
  --output "$tmp/kernel" --known-poses --iterations 1 --no-ba --kernel-refinement 1 \
  --ray-refinement 0 --threads 2 >"$tmp/kernel.log" 2>&1 || fail "kernel refine: $(cat "$tmp/kernel.log")"
grep -q "refine 1" "$tmp/kernel.log" || fail "no progress bar: $(cat "$tmp/kernel.log")"
python3 - "$tmp/kernel/refine_summary.json" <<'PY' || fail "$(cat "$tmp/kernel/refine_summary.json")"
import json, sys
it = json.load(open(sys.argv[1]))["iterations"][0]
assert it["num_tracks"] > 0 and it["tracks_per_second"] > 0 and it["ray_refinement"] is None, it
PY
auc1="$("$prog" evaluate poses --gt "$tmp/scene/sparse" --model "$tmp/refined" --json |
  python3 -c 'import json,sys; d=json.load(sys.stdin); print(d["auc"][0]["auc_percent"])')"
python3 -c "import sys; sys.exit(0 if $auc1 > 99.9 else 1)" || fail "AUC@1 $auc1"

# --fix-intrinsics: poses and points move, cameras stay exactly as given.
"$prog" --log-level warn refine --images "$tmp/scene/images" --model "$tmp/initial" \
  --output "$tmp/fixed_k" --fix-intrinsics --iterations 1 --threads 2 >/dev/null 2>&1 ||
  fail "refine --fix-intrinsics failed"
"$prog" model-convert --input "$tmp/initial" --output "$tmp/initial_txt" --output-type txt >/dev/null
"$prog" model-convert --input "$tmp/fixed_k" --output "$tmp/fixed_k_txt" --output-type txt >/dev/null
diff <(grep -v '^#' "$tmp/initial_txt/cameras.txt") <(grep -v '^#' "$tmp/fixed_k_txt/cameras.txt") >/dev/null ||
  fail "--fix-intrinsics changed the cameras"
poses() { grep -v '^#' "$1" | awk 'NR % 2 == 1'; }
[ "$(poses "$tmp/initial_txt/images.txt")" != "$(poses "$tmp/fixed_k_txt/images.txt")" ] ||
  fail "--fix-intrinsics left the poses untouched"
# Sharded: two shards of the first iteration's tracks, then the merge (which
# refines the missing shard of a second split itself), each the model of one
# unsplit run, for the default ray refinement and the kernelized matcher.
for refiner in "" "--kernel-refinement 1 --ray-refinement 0"; do
  # shellcheck disable=SC2086  # refiner is a word list on purpose.
  run() { "$prog" --log-level warn refine --images "$tmp/scene/images" --model "$tmp/initial" \
    --iterations 2 --threads 1 $refiner "$@" >>"$tmp/shard.log" 2>&1 || fail "refine $*: $(cat "$tmp/shard.log")"; }
  rm -rf "$tmp/chunks" "$tmp/chunks3"
  run --output "$tmp/whole"
  run --shard 0/2 --chunks "$tmp/chunks"
  run --shard 1/2 --chunks "$tmp/chunks"
  [ "$(ls "$tmp/chunks" | wc -l)" -eq 2 ] || fail "chunks: $(ls "$tmp/chunks")"
  run --chunks "$tmp/chunks" --output "$tmp/merged"
  run --shard 2/3 --chunks "$tmp/chunks3"
  run --chunks "$tmp/chunks3" --output "$tmp/merged3"
  for f in cameras.bin images.bin points3D.bin; do
    cmp -s "$tmp/whole/$f" "$tmp/merged/$f" || fail "sharded refine ($refiner): $f differs"
    cmp -s "$tmp/whole/$f" "$tmp/merged3/$f" || fail "partly sharded refine ($refiner): $f differs"
  done
done
expect_error "--shard needs --chunks" refine --images "$tmp/scene/images" --model "$tmp/initial" \
  --shard 0/2
expect_error "no track shard chunks" refine --images "$tmp/scene/images" --model "$tmp/initial" \
  --chunks "$tmp/empty-chunks" --output "$tmp/x"
expect_error "--shard" refine --images "$tmp/scene/images" --model "$tmp/initial" \
  --shard 2/2 --chunks "$tmp/chunks"
expect_error "chunks of the kernelized matcher" refine --images "$tmp/scene/images" \
  --model "$tmp/initial" --chunks "$tmp/chunks" --output "$tmp/x"
expect_error "matched on another model" refine --images "$tmp/scene/images" \
  --model "$tmp/refined" --chunks "$tmp/chunks" --kernel-refinement 1 --ray-refinement 0 \
  --output "$tmp/x"

# A usage error (CLI11's message and --help hint, non-zero exit).
"$prog" refine --images "$tmp/scene/images" --model "$tmp/initial" --output "$tmp/x" \
  --fix-intrinsics --refine-principal-point >/dev/null 2>"$tmp/err" &&
  fail "--fix-intrinsics with --refine-principal-point was accepted"
grep -q "excludes" "$tmp/err" || fail "no exclusion message: $(cat "$tmp/err")"

# Bad input.
expect_error "image directory does not exist" refine --images "$tmp/none" \
  --model "$tmp/initial" --output "$tmp/x"
expect_error "not a COLMAP model" refine --images "$tmp/scene/images" --model "$tmp/none" \
  --output "$tmp/x"
mkdir -p "$tmp/empty"
expect_error "image of the model not found" refine --images "$tmp/empty" \
  --model "$tmp/initial" --output "$tmp/x"
[ -e "$tmp/x/points3D.bin" ] && fail "output written after a failure"
echo "refine.sh: ok"
