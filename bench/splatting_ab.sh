#!/usr/bin/env bash
# A/B timing of splatting_bench builds, interleaved, minimum over rounds (the
# shared machine's speed drifts by +-15 % within minutes, so single runs of
# two builds are not comparable).
#   bench/splatting_ab.sh THREADS ROUNDS BENCH_BINARY...
# Prints per binary the minimum ms per iteration: total, forward, backward, loss.
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: $0 THREADS ROUNDS BENCH_BINARY..." >&2
  exit 2
fi
threads=$1
rounds=$2
shift 2
for _ in $(seq "$rounds"); do
  for binary in "$@"; do
    OMP_NUM_THREADS=$threads "$binary" 20 160000 | grep "per iteration ms" | sed "s|^|$binary |"
  done
done | awk '{ b = $1; t = $6; f = $8; k = $10; l = $12
  if (!(b in mt) || t < mt[b]) mt[b] = t
  if (!(b in mf) || f < mf[b]) mf[b] = f
  if (!(b in mk) || k < mk[b]) mk[b] = k
  if (!(b in ml) || l < ml[b]) ml[b] = l }
  END { for (b in mt) printf "%s: total %.1f forward %.1f backward %.1f loss %.1f\n", b, mt[b], mf[b], mk[b], ml[b] }' | sort
