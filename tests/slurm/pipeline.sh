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
submit="$(cd "$(dirname "$0")/../../scripts/slurm" && pwd)/submit.sh"
tmp="$(mktemp -d)"
chmod 755 "$tmp"  # munged wants the socket's folder reachable by everyone.
fail() { echo "slurm pipeline.sh: $*" >&2; exit 1; }
skip() { echo "slurm pipeline.sh: SKIPPED: $*"; exit 77; }
export SLURM_CONF="$tmp/slurm.conf"
cleanup() {
  for f in slurmd slurmctld munged; do
    [ -s "$tmp/$f.pid" ] && kill "$(cat "$tmp/$f.pid")" 2>/dev/null || true
  done
  sleep 0.5
  for f in slurmd slurmctld munged; do
    [ -s "$tmp/$f.pid" ] && kill -9 "$(cat "$tmp/$f.pid")" 2>/dev/null || true
  done
  rm -rf "$tmp"
}
trap cleanup EXIT

for tool in munged mungekey slurmctld slurmd sbatch scontrol sinfo; do
  command -v "$tool" >/dev/null ||
    skip "$tool not installed (scripts/install-deps.sh installs munge and slurm-wlm)"
done

# Two free TCP ports for slurmctld and slurmd.
read -r ctld_port slurmd_port < <(python3 -c 'import socket
s = [socket.socket() for _ in range(2)]
for x in s: x.bind(("127.0.0.1", 0))
print(*[x.getsockname()[1] for x in s])')
host="$(hostname -s)"
# This machine's sockets, cores and threads as slurmd detects them.
hardware="$(slurmd -C | head -1 | sed 's/^NodeName=[^ ]* //; s/ RealMemory=[0-9]*//')"
mkdir -p "$tmp/state" "$tmp/spool"
cat >"$SLURM_CONF" <<CONF
ClusterName=densesfm-test
SlurmctldHost=$host(127.0.0.1)
SlurmUser=$(id -un)
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$tmp/munge.socket
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/slurmctld.pid
SlurmdPidFile=$tmp/slurmd.pid
SlurmctldLogFile=$tmp/slurmctld.log
SlurmdLogFile=$tmp/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
MpiDefault=none
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
SlurmdParameters=config_overrides
NodeName=$host NodeAddr=127.0.0.1 $hardware State=UNKNOWN
PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF

mungekey -c -k "$tmp/munge.key" >/dev/null 2>&1 || skip "mungekey cannot create a key"
munged -f --socket="$tmp/munge.socket" --key-file="$tmp/munge.key" --log-file="$tmp/munged.log" \
  --pid-file="$tmp/munged.pid" --seed-file="$tmp/munged.seed" </dev/null >/dev/null 2>&1 ||
  skip "munged does not start: $(tail -3 "$tmp/munged.log" 2>/dev/null)"
slurmctld -i </dev/null >/dev/null 2>&1 || skip "slurmctld does not start: $(tail -3 "$tmp/slurmctld.log")"
slurmd </dev/null >/dev/null 2>&1 || skip "slurmd does not start: $(tail -3 "$tmp/slurmd.log")"
for _ in $(seq 1 100); do
  [ "$(sinfo -h -o %t 2>/dev/null)" = idle ] && break
  sleep 0.2
done
[ "$(sinfo -h -o %t 2>/dev/null)" = idle ] ||
  skip "the Slurm node does not come up: $(sinfo -h 2>&1); $(tail -3 "$tmp/slurmd.log")"
echo "slurm pipeline.sh: Slurm up in $SECONDS s ($hardware)"

"$prog" synth --output "$tmp/scene" --num-images 5 --width 320 --height 240 \
  --orbit-arc 50 --supersampling 1 --num-gt-points 0 --seed 4 >/dev/null 2>&1
# The kernelized matcher is the refinement work that shards split.
cat >"$tmp/config.json" <<'JSON'
{"gaussians": {"num_iterations": 200, "densify_from": 50, "densify_interval": 50,
               "densify_until": 150, "position_lr_max_steps": 200},
 "refinement": {"refine_tracks": true, "ray_refinement": false}}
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
  local final state=""
  final="$(awk '{id = $2} END {print id}' "$tmp/submit.log")"
  for _ in $(seq 1 600); do
    state="$(scontrol show job "$final" -o 2>/dev/null | grep -o 'JobState=[A-Z_]*' | cut -d= -f2)"
    case "$state" in COMPLETED | FAILED | CANCELLED | TIMEOUT | NODE_FAIL | OUT_OF_MEMORY) break ;; esac
    sleep 0.5
  done
  [ "$state" = COMPLETED ] || fail "final job $final: ${state:-timed out}; logs:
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
