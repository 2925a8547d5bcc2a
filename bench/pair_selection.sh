#!/usr/bin/env bash
# Pair selection on the 363-view Middlebury dino hemisphere and every k-th view
# of it: retrieval (VLAD shortlists verified with SIFT, the default above 40
# images) against verifying every pair with SIFT (the shortlist set to all
# images), with the time `densesfm pairs` takes and the pairs scored against
# the GT poses (bench/pair_overlap.py).
#
#   bench/pair_selection.sh PROGRAM OUT
#
# Environment:
#   DATA     folder of shared scenes (default: ../shared/data beside the repository)
#   STEPS    subset steps k (default "4 2 1")
#   ALL_MAX  largest subset also run with every pair verified (default 363)
#   THREADS  (default 2)
# Writes OUT/dino-every-K/{images,*.txt} and the table OUT/pair_selection.md.
set -euo pipefail
prog="$(realpath "$1")"
out="$2"
root="$(cd "$(dirname "$0")/.." && pwd)"
data="${DATA:-$root/../shared/data}"
dino="$data/middlebury-dino"
[ -d "$dino/gt-colmap" ] || { echo "pair_selection.sh: no $dino/gt-colmap (set DATA)" >&2; exit 2; }
mkdir -p "$out"
out="$(realpath "$out")"
table="$out/pair_selection.md"
echo "| views | selection | pairs verified | pairs | seconds | GT overlap |" >"$table"
echo "|---|---|---:|---:|---:|---|" >>"$table"
for k in ${STEPS:-4 2 1}; do
  dir="$out/dino-every-$k"
  rm -rf "$dir" && mkdir -p "$dir/images"
  (cd "$dino" && ls dino*.png | sort | awk -v k="$k" '(NR - 1) % k == 0') >"$dir/names.txt"
  while read -r name; do ln -s "$dino/$name" "$dir/images/$name"; done <"$dir/names.txt"
  n=$(wc -l <"$dir/names.txt")
  modes="retrieval"
  [ "$n" -le "${ALL_MAX:-363}" ] && modes="$modes all"
  for mode in $modes; do
    shortlist=40
    [ "$mode" = all ] && shortlist=$((n - 1))
    echo "{\"matching\": {\"pair_selection\": \"retrieval\", \"retrieval_shortlist\": $shortlist}}" \
      >"$dir/$mode.json"
    start=$(date +%s%N)
    "$prog" --log-level warn pairs "$dir/images" "$dir/$mode-pairs.txt" --config "$dir/$mode.json" \
      --threads "${THREADS:-2}" >"$dir/$mode.log"
    seconds=$(( ($(date +%s%N) - start) / 1000000000 ))
    verified=$(grep -o '[0-9]* retrieved pairs verified' "$dir/$mode.log" | cut -d' ' -f1)
    score=$(python3 "$root/bench/pair_overlap.py" "$dino/gt-colmap" "$dir/$mode-pairs.txt" 5)
    pairs=$(grep -vc '^#' "$dir/$mode-pairs.txt")
    printf '| %s | %s | %s | %s | %s | %s |\n' "$n" "$mode" "$verified" "$pairs" "$seconds" \
      "${score#* pairs, }" >>"$table"
  done
done
cat "$table"
