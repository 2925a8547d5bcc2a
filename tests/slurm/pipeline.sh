#!/usr/bin/env bash
# scripts/slurm/submit.sh on a real Slurm: starts munged, slurmctld and slurmd
# on this machine from a generated slurm.conf (one node with this machine's
# cores, non-default ports, everything in a temporary folder), submits a
# synthetic scene with N = 4 and checks that the match store and the final
# model are byte-identical to `densesfm reconstruct --threads 1` of the scene.
# Then one stored pair is deleted and the script run again: only that pair is
# matched again and the model stays the same. Every daemon started here is
# stopped on exit. Exits 77 (CTest: skipped) where the daemons cannot start.
# Argument 1 is the densesfm program.
set -euo pipefail
prog="$(realpath "$1")"
slurm_scripts="$(cd "$(dirname "$0")/../../scripts/slurm" && pwd)"
submit="$slurm_scripts/submit.sh"
# shellcheck source=../../scripts/slurm/local-cluster.sh
source "$slurm_scripts/local-cluster.sh"
tmp="$(mktemp -d)"
fail() { echo "slurm pipeline.sh: $*" >&2; exit 1; }
skip() { echo "slurm pipeline.sh: SKIPPED: $*"; exit 77; }
cleanup() {
  local_slurm_stop "$tmp"
  rm -rf "$tmp"
}
trap cleanup EXIT

local_slurm_start "$tmp" || skip "$LOCAL_SLURM_ERROR"
echo "slurm pipeline.sh: Slurm up in $SECONDS s"

"$prog" synth --output "$tmp/scene" --num-images 5 --width 320 --height 240 \
  --orbit-arc 50 --supersampling 1 --num-gt-points 0 --seed 4 >/dev/null 2>&1
# The default refinement (the ray refinement) is the work the refinement
# shards split; the config reaches every job.
cat >"$tmp/config.json" <<'JSON'
{"gaussians": {"num_iterations": 200, "densify_from": 50, "densify_interval": 50,
               "densify_until": 150, "position_lr_max_steps": 200}}
JSON
start=$SECONDS
"$prog" --log-level warn reconstruct --images "$tmp/scene/images" --output "$tmp/local" \
  --config "$tmp/config.json" --threads 1 >"$tmp/local.log" 2>&1 ||
  fail "local reconstruct: $(tail -5 "$tmp/local.log")"
echo "slurm pipeline.sh: local reconstruct --threads 1 $((SECONDS - start)) s"

# Submits the chain and waits for its final job; prints the submit output.
run_chain() {
  DENSESFM="$prog" DENSESFM_CONFIG="$tmp/config.json" CPUS_PER_TASK=1 \
    bash "$submit" "$tmp/scene/images" "$tmp/cluster" 4 </dev/null >"$tmp/submit.log" 2>&1 ||
    fail "submit.sh: $(cat "$tmp/submit.log")"
  local final
  final="$(awk '{id = $2} END {print id}' "$tmp/submit.log")"
  local_slurm_wait "$final" 300 || fail "final $LOCAL_SLURM_ERROR; logs:
$(tail -n 5 "$tmp/cluster/slurm-logs/"*.log 2>/dev/null)"
}

start=$SECONDS
run_chain
echo "slurm pipeline.sh: Slurm chain ($(wc -l <"$tmp/submit.log") jobs, 4 tasks per array) $((SECONDS - start)) s"
grep -q "^match [0-9]" "$tmp/submit.log" && grep -q "^refine-2 [0-9]" "$tmp/submit.log" ||
  fail "jobs: $(cat "$tmp/submit.log")"
compare() {
  local n=0 f
  for f in "$tmp/local/stages/matches/"*.dsfm-matches; do
    cmp -s "$f" "$tmp/cluster/matches/$(basename "$f")" || fail "match store: $(basename "$f") differs"
    n=$((n + 1))
  done
  [ "$n" -eq 10 ] && [ "$(ls "$tmp/cluster/matches" | wc -l)" -eq 10 ] ||
    fail "match stores: $n local pairs, cluster has $(ls "$tmp/cluster/matches")"
  for f in cameras.bin images.bin points3D.bin; do
    cmp -s "$tmp/local/sparse/$f" "$tmp/cluster/model/sparse/$f" || fail "final model: $f differs"
  done
}
compare
grep -q '"track_shards": 4' "$tmp/cluster/model/stages/refined-2/stage.json" ||
  fail "refinement did not use the 4 track shards"

# A lost pair: the rerun matches only it, everything else is reused.
victim="$(ls "$tmp/cluster/matches/"*.dsfm-matches | head -1)"
rm "$victim"
start=$SECONDS
run_chain
compare
[ "$(cat "$tmp/cluster/slurm-logs/"match-*.log |
  grep -cE "^[0-9]+ pairs: 1 matched, [1-9][0-9]* already stored, 0 failed")" -eq 1 ] ||
  fail "the rerun did not match just the lost pair: $(cat "$tmp/cluster/slurm-logs/"match-*.log)"
echo "slurm pipeline.sh: rerun $((SECONDS - start)) s; ok ($SECONDS s)"
