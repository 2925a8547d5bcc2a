#!/usr/bin/env bash
# A one-node Slurm on this machine, for tests and benchmarks of
# scripts/slurm/submit.sh. Source it, then:
#
#   local_slurm_start DIR   starts munged, slurmctld and slurmd from a generated
#                           slurm.conf in DIR (one node with this machine's
#                           cores, free TCP ports, state and logs in DIR) and
#                           exports SLURM_CONF; returns 1 with the reason in
#                           LOCAL_SLURM_ERROR where the daemons cannot start
#   local_slurm_stop DIR    stops every daemon local_slurm_start started
#   local_slurm_wait JOB [TIMEOUT_S]
#                           waits for a job to end; returns 0 when it COMPLETED,
#                           else 1 with its state in LOCAL_SLURM_ERROR

local_slurm_start() {
  local dir="$1" tool ctld_port slurmd_port host hardware
  LOCAL_SLURM_ERROR=""
  chmod 755 "$dir"  # munged wants the socket's folder reachable by everyone.
  for tool in munged mungekey slurmctld slurmd sbatch scontrol sinfo; do
    command -v "$tool" >/dev/null || {
      LOCAL_SLURM_ERROR="$tool not installed (scripts/install-deps.sh installs munge and slurm-wlm)"
      return 1
    }
  done
  export SLURM_CONF="$dir/slurm.conf"
  read -r ctld_port slurmd_port < <(python3 -c 'import socket
s = [socket.socket() for _ in range(2)]
for x in s: x.bind(("127.0.0.1", 0))
print(*[x.getsockname()[1] for x in s])')
  host="$(hostname -s)"
  # This machine's sockets, cores and threads as slurmd detects them.
  hardware="$(slurmd -C | head -1 | sed 's/^NodeName=[^ ]* //; s/ RealMemory=[0-9]*//')"
  mkdir -p "$dir/state" "$dir/spool"
  cat >"$SLURM_CONF" <<CONF
ClusterName=densesfm-local
SlurmctldHost=$host(127.0.0.1)
SlurmUser=$(id -un)
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/munge.socket
SlurmctldPort=$ctld_port
SlurmdPort=$slurmd_port
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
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
PartitionName=local Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
  mungekey -c -k "$dir/munge.key" >/dev/null 2>&1 || {
    LOCAL_SLURM_ERROR="mungekey cannot create a key"
    return 1
  }
  munged -f --socket="$dir/munge.socket" --key-file="$dir/munge.key" \
    --log-file="$dir/munged.log" --pid-file="$dir/munged.pid" --seed-file="$dir/munged.seed" \
    </dev/null >/dev/null 2>&1 || {
    LOCAL_SLURM_ERROR="munged does not start: $(tail -3 "$dir/munged.log" 2>/dev/null)"
    return 1
  }
  slurmctld -i </dev/null >/dev/null 2>&1 || {
    LOCAL_SLURM_ERROR="slurmctld does not start: $(tail -3 "$dir/slurmctld.log")"
    return 1
  }
  slurmd </dev/null >/dev/null 2>&1 || {
    LOCAL_SLURM_ERROR="slurmd does not start: $(tail -3 "$dir/slurmd.log")"
    return 1
  }
  for _ in $(seq 1 100); do
    [ "$(sinfo -h -o %t 2>/dev/null)" = idle ] && return 0
    sleep 0.2
  done
  LOCAL_SLURM_ERROR="the Slurm node does not come up: $(sinfo -h 2>&1); $(tail -3 "$dir/slurmd.log")"
  return 1
}

local_slurm_stop() {
  local dir="$1" f
  for f in slurmd slurmctld munged; do
    [ -s "$dir/$f.pid" ] && kill "$(cat "$dir/$f.pid")" 2>/dev/null || true
  done
  sleep 0.5
  for f in slurmd slurmctld munged; do
    [ -s "$dir/$f.pid" ] && kill -9 "$(cat "$dir/$f.pid")" 2>/dev/null || true
  done
}

local_slurm_wait() {
  local job="$1" timeout="${2:-300}" state="" start=$SECONDS
  while [ $((SECONDS - start)) -lt "$timeout" ]; do
    state="$(scontrol show job "$job" -o 2>/dev/null | grep -o 'JobState=[A-Z_]*' | cut -d= -f2)"
    case "$state" in COMPLETED | FAILED | CANCELLED | TIMEOUT | NODE_FAIL | OUT_OF_MEMORY) break ;; esac
    sleep 0.5
  done
  [ "$state" = COMPLETED ] && return 0
  LOCAL_SLURM_ERROR="job $job: ${state:-timed out after $timeout s}"
  return 1
}
