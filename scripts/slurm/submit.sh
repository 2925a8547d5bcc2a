#!/usr/bin/env bash
# Submits a densesfm reconstruction to Slurm as a chain of dependent jobs:
#
#   scripts/slurm/submit.sh IMAGES OUTPUT N
#
# IMAGES (the photo folder) and OUTPUT must be on a filesystem that every node
# sees; N is the number of array tasks for the parallel stages. The jobs, each
# started once the previous one succeeded (--dependency=afterok):
#
#   pairs           densesfm pairs: the image pairs to match -> OUTPUT/pairs.txt
#   match[0..N-1]   densesfm match --shard $SLURM_ARRAY_TASK_ID/N: one block of
#                   the pairs each, all into the match store OUTPUT/matches/
#   map             reconstruct --stop-after extended: initial SfM and track
#                   extension on one node -> OUTPUT/model/ (reconstruct's folder)
#   refine-K[0..N-1] reconstruct --refine-shard $SLURM_ARRAY_TASK_ID/N: one block
#                   of the tracks of refinement iteration K each
#   merge-K         reconstruct --resume: applies the N track chunks, then bundle
#                   adjustment; the last one writes OUTPUT/model/sparse etc.
#
# When a job fails, the jobs after it are cancelled (--kill-on-invalid-dep).
# Running the same command again resubmits the chain; whatever finished (pairs
# in the store, stages, track chunks) is skipped, so only the failed work runs
# again. The result is the model `densesfm reconstruct` makes on one machine.
#
# Environment:
#   DENSESFM         the program (default: densesfm on PATH)
#   DENSESFM_CONFIG  reconstruct --config JSON for every job (default: none)
#   CPUS_PER_TASK    cores of each job, passed as --threads (default 1)
#   SBATCH_OPTIONS   more sbatch options for every job, e.g. "--partition=cpu"
# Prints one line per job, NAME JOBID, the final job last; Slurm's logs go to
# OUTPUT/slurm-logs/.
set -euo pipefail

usage() { echo "usage: $0 IMAGES OUTPUT N" >&2; exit 2; }
[ $# -eq 3 ] || usage
images="$(realpath "$1")" || { echo "$0: $1: image folder not found" >&2; exit 1; }
[ -d "$images" ] || { echo "$0: $1: not a folder" >&2; exit 1; }
mkdir -p "$2"
output="$(realpath "$2")"
n="$3"
[[ "$n" =~ ^[1-9][0-9]*$ ]] || { echo "$0: N '$n' must be a positive integer" >&2; exit 1; }
prog="$(command -v "${DENSESFM:-densesfm}")" ||
  { echo "$0: ${DENSESFM:-densesfm}: program not found (set DENSESFM)" >&2; exit 1; }
cpus="${CPUS_PER_TASK:-1}"
config=()
if [ -n "${DENSESFM_CONFIG:-}" ]; then config=(--config "$(realpath "$DENSESFM_CONFIG")"); fi
command -v sbatch >/dev/null || { echo "$0: sbatch not found (is this a Slurm login node?)" >&2; exit 1; }

# The stages this configuration has.
read -r iterations skip_extension < <("$prog" reconstruct --print-config "${config[@]}" |
  python3 -c 'import json, sys; c = json.load(sys.stdin)
print(c["refinement"]["num_iterations"], int(c["skip_extension"]))')
mapped_stage=extended
[ "$skip_extension" = 1 ] && mapped_stage=initial

logs="$output/slurm-logs"
mkdir -p "$logs"
quote() { printf '%q ' "$@"; }
# submit NAME ARRAY COMMAND: COMMAND is shell text run by the job, after $job.
job=""
submit() {
  local name="$1" array="$2" command="$3" log="$logs/$1-%j.log" id
  local args=(--parsable --job-name="densesfm-$name" --cpus-per-task="$cpus")
  if [ -n "$array" ]; then args+=(--array="$array"); log="$logs/$name-%A_%a.log"; fi
  if [ -n "$job" ]; then args+=(--dependency="afterok:$job" --kill-on-invalid-dep=yes); fi
  # shellcheck disable=SC2086  # SBATCH_OPTIONS is a word list on purpose.
  id="$(sbatch "${args[@]}" --output="$log" ${SBATCH_OPTIONS:-} --wrap="set -e; $command")"
  job="${id%%;*}"
  echo "$name $job"
}

pairs="$output/pairs.txt"
store="$output/matches"
model="$output/model"
task='"$SLURM_ARRAY_TASK_ID/'"$n"'"'
reconstruct="$(quote "$prog" reconstruct --images "$images" --output "$model" --matches "$store" \
  --threads "$cpus" "${config[@]}") --resume"

# The pair list is made once: the match tasks of a rerun must split the same list.
submit pairs "" "test -s $(quote "$pairs") || $(quote "$prog" pairs "$images" "$pairs" \
  --threads "$cpus" "${config[@]}")"
submit match "0-$((n - 1))" "$(quote "$prog" match --images "$images" --output "$store" \
  --pairs "$pairs" --threads "$cpus" "${config[@]}") --shard $task"
if [ "$iterations" -eq 0 ]; then
  submit map "" "$reconstruct"
else
  submit map "" "$reconstruct --stop-after $mapped_stage"
fi
for k in $(seq 1 "$iterations"); do
  submit "refine-$k" "0-$((n - 1))" "$reconstruct --stop-after refined-$k --refine-shard $task"
  if [ "$k" -eq "$iterations" ]; then
    submit "merge-$k" "" "$reconstruct"
  else
    submit "merge-$k" "" "$reconstruct --stop-after refined-$k"
  fi
done
