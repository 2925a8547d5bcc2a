#!/usr/bin/env bash
# Kill and resume: `reconstruct --threads 1` once uninterrupted, then again
# killed with SIGKILL at random moments and continued with --resume until it
# finishes; the final models (sparse/*.bin, points.ply) must be identical.
#
#   scripts/check-resume.sh PROGRAM IMAGES OUT [KILLS]
#
# KILLS (default 3) kills land uniformly in the uninterrupted run's wall time;
# RANDOM_SEED (environment) makes them repeatable. Extra reconstruct flags go
# in RECONSTRUCT_ARGS. Prints each kill's moment and stage, then "identical"
# or the differing files (exit 1).
set -euo pipefail
prog="$(realpath "$1")"
images="$(realpath "$2")"
out="$3"
kills="${4:-3}"
mkdir -p "$out"
out="$(realpath "$out")"
RANDOM="${RANDOM_SEED:-$$}"
# exec: a run started in the background is the densesfm process itself, so
# the kill reaches it.
# shellcheck disable=SC2086  # RECONSTRUCT_ARGS is a word list on purpose.
run() { exec "$prog" --log-level warn reconstruct --images "$images" --output "$1" --threads 1 \
  ${RECONSTRUCT_ARGS:-} "${@:2}"; }

rm -rf "$out/whole" "$out/killed"
start=$(date +%s)
(run "$out/whole") >"$out/whole.log" 2>&1
seconds=$(( $(date +%s) - start ))
echo "uninterrupted: ${seconds} s"

moments=()
for _ in $(seq "$kills"); do moments+=( $(( 1 + RANDOM % (seconds > 1 ? seconds : 1) )) ); done
mapfile -t moments < <(printf '%s\n' "${moments[@]}" | sort -n)
elapsed=0 flag=()
for moment in "${moments[@]}"; do
  wait_for=$(( moment - elapsed ))
  [ "$wait_for" -gt 0 ] || wait_for=1
  (run "$out/killed" "${flag[@]}") >>"$out/killed.log" 2>&1 &
  pid=$!
  sleep "$wait_for"
  if kill -0 "$pid" 2>/dev/null; then
    kill -9 "$pid"
    wait "$pid" 2>/dev/null || true
    stage=""
    for work in "$out/killed/stages/"*.work "$out/killed/stages/"*.tmp; do
      if [ -e "$work" ]; then stage="$stage $(basename "${work%.*}")"; fi
    done
    echo "killed at ${moment} s (working on:${stage:- matches, or between stages})"
  else
    wait "$pid"
    echo "finished before the kill at ${moment} s"
  fi
  elapsed=$moment
  flag=(--resume)
done
(run "$out/killed" "${flag[@]}") >>"$out/killed.log" 2>&1
different=()
for f in sparse/cameras.bin sparse/images.bin sparse/points3D.bin points.ply; do
  cmp -s "$out/whole/$f" "$out/killed/$f" || different+=("$f")
done
if [ "${#different[@]}" -gt 0 ]; then
  echo "differ: ${different[*]}"
  exit 1
fi
echo "identical"
