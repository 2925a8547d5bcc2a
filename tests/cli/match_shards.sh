#!/usr/bin/env bash
# `densesfm pairs` (exhaustive, sequential, retrieval) + `densesfm match --pairs
# --shard I/N`: three shards filling one store at once give the same files as one
# unsharded run; a shard killed with kill -9 and run again skips its finished
# pairs and leaves no temporary file; `reconstruct --matches STORE` matches
# nothing more and gives the same model as a reconstruct that matched itself.
# Argument 1 is the densesfm program.
set -euo pipefail
prog="$1"
tmp="$(mktemp -d)"
pids=()
cleanup() { for p in "${pids[@]}"; do kill -9 "$p" 2>/dev/null || true; done; rm -rf "$tmp"; }
trap cleanup EXIT
fail() { echo "match_shards.sh: $*" >&2; exit 1; }

"$prog" synth --output "$tmp/scene" --num-images 5 --width 320 --height 240 \
  --orbit-arc 50 --supersampling 1 --num-gt-points 0 --seed 4 >/dev/null 2>&1
images="$tmp/scene/images"

"$prog" pairs "$images" "$tmp/pairs.txt" >"$tmp/pairs.log" || fail "pairs: $(cat "$tmp/pairs.log")"
[ "$(grep -vc '^#' "$tmp/pairs.txt")" -eq 10 ] || fail "5 images, not 10 pairs: $(cat "$tmp/pairs.txt")"
# Video-style pairs; retrieval over 5 images with 2 partners each; a bad mode names itself.
"$prog" pairs "$images" "$tmp/seq.txt" --pair-selection sequential:2 >/dev/null
[ "$(grep -vc '^#' "$tmp/seq.txt")" -eq 7 ] || fail "sequential:2 of 5 images: $(cat "$tmp/seq.txt")"
"$prog" --log-level warn pairs "$images" "$tmp/ret.txt" --pair-selection retrieval --top-k 2 >/dev/null
n=$(grep -vc '^#' "$tmp/ret.txt")
[ "$n" -ge 5 ] && [ "$n" -le 10 ] || fail "retrieval with 2 partners each: $(cat "$tmp/ret.txt")"
set +e
"$prog" pairs "$images" "$tmp/bad.txt" --pair-selection sequential:0 2>"$tmp/err"; code=$?
set -e
[ "$code" -eq 1 ] && grep -q "pair selection 'sequential:0'" "$tmp/err" || fail "$(cat "$tmp/err")"
set +e
"$prog" match --images "$images" --output "$tmp/x" --shard 0/2 2>"$tmp/err"; code=$?
"$prog" match --images "$images" --output "$tmp/x" --pairs "$tmp/pairs.txt" --shard 2/2 \
  2>>"$tmp/err"; code2=$?
set -e
[ "$code" -eq 1 ] && [ "$code2" -eq 1 ] && grep -q "needs --pairs" "$tmp/err" &&
  grep -q "\-\-shard '2/2': expected I/N with 0 <= I < N" "$tmp/err" || fail "$(cat "$tmp/err")"

"$prog" --log-level warn match --images "$images" --output "$tmp/whole" --threads 1 >/dev/null
for i in 0 1 2; do
  "$prog" --log-level warn match --images "$images" --output "$tmp/store" \
    --pairs "$tmp/pairs.txt" --shard "$i/3" --threads 1 >"$tmp/shard$i.log" 2>&1 &
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p" || fail "a shard failed: $(cat "$tmp"/shard*.log)"; done
pids=()
grep -q "^3 pairs: " "$tmp/shard0.log" && grep -q "^4 pairs: " "$tmp/shard2.log" ||
  fail "shard sizes: $(cat "$tmp"/shard*.log)"
diff -r "$tmp/whole" "$tmp/store" >/dev/null || fail "sharded store differs from the unsharded one"

# Killed once its first pair is stored; the rerun skips the stored pairs.
rm -rf "$tmp/killed"
"$prog" --log-level warn match --images "$images" --output "$tmp/killed" \
  --pairs "$tmp/pairs.txt" --shard 0/1 --threads 1 >/dev/null 2>&1 &
pids=($!)
for _ in $(seq 1 600); do ls "$tmp/killed/"*.dsfm-matches >/dev/null 2>&1 && break; sleep 0.05; done
kill -9 "${pids[0]}" 2>/dev/null || fail "matching ended before it could be killed"
wait "${pids[0]}" 2>/dev/null || true
pids=()
stored=$(ls "$tmp/killed/"*.dsfm-matches | wc -l)
[ "$stored" -lt 10 ] || fail "all pairs finished before the kill"
# What a writer killed inside a write leaves (a temporary sibling), 20 minutes old.
stale="$(ls "$tmp/killed/"*.dsfm-matches | head -1).tmp.othernode.77.0"
echo partial >"$stale"
touch -d "20 minutes ago" "$stale"
"$prog" match --images "$images" --output "$tmp/killed" --pairs "$tmp/pairs.txt" \
  --shard 0/1 --threads 1 >"$tmp/rerun.log" 2>&1 || fail "rerun: $(cat "$tmp/rerun.log")"
grep -q "^10 pairs: $((10 - stored)) matched, $stored already stored" "$tmp/rerun.log" ||
  fail "rerun did not skip the stored pairs: $(cat "$tmp/rerun.log")"
grep -q "removed 1 temporary files of killed runs" "$tmp/rerun.log" || fail "$(cat "$tmp/rerun.log")"
diff -r "$tmp/whole" "$tmp/killed" >/dev/null || fail "killed and rerun store differs"

# reconstruct on the sharded store: nothing left to match, same model.
recon() {  # output, extra args...
  local out="$1"; shift
  "$prog" --log-level warn reconstruct --images "$images" --output "$out" --threads 1 \
    --skip-extension --refine-iterations 0 "$@"
}
recon "$tmp/own" >"$tmp/own.log" 2>&1 || fail "reconstruct: $(tail -5 "$tmp/own.log")"
recon "$tmp/from-shards" --matches "$tmp/store" >"$tmp/fs.log" 2>&1 ||
  fail "reconstruct --matches: $(tail -5 "$tmp/fs.log")"
grep -q '"already_stored": 10' "$tmp/from-shards/stages/matches/stage.json" ||
  fail "reconstruct matched again: $(cat "$tmp/from-shards/stages/matches/stage.json")"
for f in "$tmp/own/stages/matches/"*.dsfm-matches; do
  cmp -s "$f" "$tmp/store/$(basename "$f")" || fail "$(basename "$f") differs from reconstruct's"
done
for f in cameras.bin images.bin points3D.bin; do
  cmp -s "$tmp/own/sparse/$f" "$tmp/from-shards/sparse/$f" || fail "sparse/$f differs"
done
set +e
recon "$tmp/from-shards" --matches "$tmp/whole" --resume >"$tmp/other.log" 2>&1; code=$?
set -e
[ "$code" -eq 1 ] && grep -q "cannot resume: --matches names another match store" "$tmp/other.log" ||
  fail "resume with another store: $(cat "$tmp/other.log")"
echo "match_shards.sh: ok ($SECONDS s)"
