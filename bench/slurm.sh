#!/usr/bin/env bash
# scripts/slurm/submit.sh against one process on the same photos: starts a
# one-node Slurm on this machine (scripts/slurm/local-cluster.sh), runs
# `densesfm reconstruct --threads 1` and the N-task chain of submit.sh (each
# job on one core), and checks that the match stores and the final models are
# byte-identical. On a single node the array tasks share its cores, so the
# times check that the chain costs little on top of the work, not a speed-up.
#
#   bench/slurm.sh PROGRAM IMAGES OUT [N]
#
# N: array tasks (default 4). Environment: DENSESFM_CONFIG (reconstruct
# --config for both runs). Writes OUT/{local,cluster}/, OUT/slurm.md (the
# table of docs/BENCHMARKS.md, "Cluster") and exits 1 when the results differ.
set -euo pipefail
prog="$(realpath "$1")"
images="$(realpath "$2")"
out="$3"
n="${4:-4}"
root="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck source=../scripts/slurm/local-cluster.sh
source "$root/scripts/slurm/local-cluster.sh"
[ -x /usr/bin/time ] || { echo "slurm.sh: /usr/bin/time missing (apt-get install time)" >&2; exit 2; }
rm -rf "$out"
mkdir -p "$out/slurm"
out="$(realpath "$out")"
trap 'local_slurm_stop "$out/slurm"' EXIT
local_slurm_start "$out/slurm" || { echo "slurm.sh: $LOCAL_SLURM_ERROR" >&2; exit 2; }
config=()
[ -n "${DENSESFM_CONFIG:-}" ] && config=(--config "$(realpath "$DENSESFM_CONFIG")")

echo "slurm.sh: reconstruct --threads 1"
/usr/bin/time -f "%e %M" -o "$out/local.time" "$prog" reconstruct --images "$images" \
  --output "$out/local" --threads 1 "${config[@]}" >"$out/local.log" 2>&1 ||
  { echo "slurm.sh: local reconstruct failed, see $out/local.log" >&2; exit 1; }

echo "slurm.sh: submit.sh with $n tasks"
start=$SECONDS
DENSESFM="$prog" CPUS_PER_TASK=1 bash "$root/scripts/slurm/submit.sh" "$images" "$out/cluster" "$n" \
  >"$out/submit.log" 2>&1 || { echo "slurm.sh: submit.sh: $(cat "$out/submit.log")" >&2; exit 1; }
final="$(awk '{id = $2} END {print id}' "$out/submit.log")"
local_slurm_wait "$final" 36000 ||
  { echo "slurm.sh: final $LOCAL_SLURM_ERROR; logs in $out/cluster/slurm-logs" >&2; exit 1; }
cluster_seconds=$((SECONDS - start))

same=yes
pairs=0
for f in "$out/local/stages/matches/"*.dsfm-matches; do
  cmp -s "$f" "$out/cluster/matches/$(basename "$f")" || { same=no; echo "slurm.sh: $(basename "$f") differs"; }
  pairs=$((pairs + 1))
done
for f in cameras.bin images.bin points3D.bin; do
  cmp -s "$out/local/sparse/$f" "$out/cluster/model/sparse/$f" || { same=no; echo "slurm.sh: sparse/$f differs"; }
done
read -r local_seconds local_kb <"$out/local.time"
jobs="$(wc -l <"$out/submit.log")"
stats="$("$prog" evaluate model --model "$out/local/sparse" --json | python3 -c 'import json, sys
d = json.load(sys.stdin)
print(d["num_registered_images"], d["num_points3D"])')"
read -r registered points <<<"$stats"
{
  echo "| images | pairs | registered | points | reconstruct --threads 1 | Slurm, $n tasks ($jobs jobs) | identical |"
  echo "|---|---|---|---|---|---|---|"
  echo "| $(ls "$images" | wc -l) | $pairs | $registered | $points | ${local_seconds} s, $((local_kb / 1024)) MB | ${cluster_seconds} s | $same |"
} | tee "$out/slurm.md"
[ "$same" = yes ]
