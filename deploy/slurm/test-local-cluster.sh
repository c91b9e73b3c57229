#!/bin/bash
# A real Slurm test of the shard scripts (issue 18), run by .ci/run: starts a one-node cluster
# on this machine (munged, slurmctld, slurmd; 2 CPUs; no cgroups), submits the job array of a
# shared clip in 4 shards and the merge job (deploy/slurm/submit.sh), waits for them, checks
# that the merged tracks are exactly the single-process run's, then resubmits the array after removing one
# shard's finished mark (a task killed before the end) and checks that only that shard is
# redone. The cluster is stopped on exit, whatever happens.
#
#   deploy/slurm/test-local-cluster.sh [SHIMMER_BINARY]
#
# Needs root (it starts the daemons) and Debian's slurm-wlm and munge (installed with apt-get
# when absent). When Slurm cannot start or a job fails, it exits 1 with the reason and the
# daemons' logs; it never passes without having run the jobs. About 2–3 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/../.."
root=$(pwd)
shimmer=$(realpath "${1:-target/release/shimmer}")
# DAVIS car-roundabout at half size: 75 frames of 427 × 240, a car tracked through the whole
# clip (so across the 3 seams of 4 shards) and a second one at the end.
clip=../shared/data/moving_camera/car-roundabout/JPEGImages
n=4

fail() {
  echo "slurm test: FAILED: $*" >&2
  exit 1
}
[ -x "$shimmer" ] || fail "$shimmer: no shimmer binary (build it: cargo build --release -p shimmer-cli)"
[ -e "$clip" ] || fail "$clip: the shared clip is absent"
[ "$(id -u)" = 0 ] || fail "must run as root to start munged, slurmctld and slurmd"

if ! command -v slurmctld >/dev/null 2>&1 || ! command -v munged >/dev/null 2>&1; then
  echo "slurm test: installing slurm-wlm and munge"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends slurm-wlm munge >/dev/null || fail "apt-get install slurm-wlm munge"
fi

tmp=$(mktemp -d /tmp/shimmer-slurm.XXXXXX)
conf=$tmp/slurm.conf
export SLURM_CONF=$conf
pids=()
stop_cluster() {
  local rc=$?
  set +e
  if [ -f "$conf" ]; then
    scancel --quiet --user=root >/dev/null 2>&1
  fi
  for p in "${pids[@]}"; do
    kill "$p" 2>/dev/null
  done
  for p in "${pids[@]}"; do
    for _ in $(seq 50); do kill -0 "$p" 2>/dev/null || break; sleep 0.1; done
    kill -9 "$p" 2>/dev/null
  done
  if [ "$rc" != 0 ]; then
    for f in "$tmp"/log/*.log "$tmp"/run/logs/*.out; do
      [ -f "$f" ] && { echo "--- $f (last lines)"; tail -n 25 "$f"; }
    done
  fi
  rm -rf "$tmp"
  exit "$rc"
}
trap stop_cluster EXIT
mkdir -p "$tmp"/{log,state,spool,munge,run}
# The pipeline with its stages local in time: no decomposition, no outlier test (κ so large that
# nothing is flagged), to keep this test of the cluster's mechanics short. (The default pipeline's
# shards equal a single run too once their reads lie on the stream's window grid, which the
# library's tests and bench/shard_bench.py check, docs/cluster.md; on this 75-frame clip each
# shard would read nearly every frame.) Every owned frame of a shard is computed from the same
# frames as in the single run, and the merged run must be the single run exactly.
printf '[outliers]\nkappa = 1e9\n[decompose]\ntransform = "none"\n' >"$tmp/local.toml"
read_opts=(--scale 0.5 --config "$tmp/local.toml")

# munged with its own key, socket and files under $tmp (nothing of the system's is touched).
dd if=/dev/urandom of="$tmp/munge/munge.key" bs=1024 count=1 status=none
chmod 600 "$tmp/munge/munge.key"
chmod 700 "$tmp/munge"
munged --force --key-file="$tmp/munge/munge.key" --socket="$tmp/munge/munge.socket" \
  --pid-file="$tmp/munge/munged.pid" --log-file="$tmp/log/munged.log" --seed-file="$tmp/munge/munged.seed" \
  || fail "munged did not start: $(tail -n 3 "$tmp/log/munged.log" 2>/dev/null)"
pids+=("$(cat "$tmp/munge/munged.pid")")
munge --socket="$tmp/munge/munge.socket" -n | unmunge --socket="$tmp/munge/munge.socket" >/dev/null \
  || fail "munge cannot encode and decode a credential"

host=$(hostname -s)
mem_mib=$(($(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 * 9 / 10))
# Ports: pick two free ones, so that a Slurm already on the machine is not disturbed.
read -r p1 p2 < <(python3 - <<'EOF' 2>/dev/null || echo "16817 16818"
import socket
s = [socket.socket() for _ in range(2)]
for x in s:
    x.bind(("127.0.0.1", 0))
print(*(x.getsockname()[1] for x in s))
EOF
)
cat >"$conf" <<EOF
ClusterName=shimmerci
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
SlurmctldPort=$p1
SlurmdPort=$p2
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$tmp/munge/munge.socket
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/slurmctld.pid
SlurmdPidFile=$tmp/slurmd.pid
SlurmctldLogFile=$tmp/log/slurmctld.log
SlurmdLogFile=$tmp/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SlurmdParameters=config_overrides
ReturnToService=2
MinJobAge=3600
SlurmctldTimeout=30
SlurmdTimeout=30
NodeName=$host CPUs=2 RealMemory=$mem_mib State=UNKNOWN
PartitionName=ci Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
slurmctld -c -f "$conf" || fail "slurmctld did not start: $(tail -n 5 "$tmp/log/slurmctld.log" 2>/dev/null)"
for _ in $(seq 100); do [ -s "$tmp/slurmctld.pid" ] && break; sleep 0.1; done
pids+=("$(cat "$tmp/slurmctld.pid")")
slurmd -f "$conf" -N "$host" || fail "slurmd did not start: $(tail -n 5 "$tmp/log/slurmd.log" 2>/dev/null)"
for _ in $(seq 100); do [ -s "$tmp/slurmd.pid" ] && break; sleep 0.1; done
pids+=("$(cat "$tmp/slurmd.pid")")
state=""
for _ in $(seq 60); do
  state=$(sinfo -h -n "$host" -o %T 2>/dev/null || true)
  case $state in idle | mixed | allocated) break ;; esac
  sleep 1
done
case $state in
  idle | mixed | allocated) echo "slurm test: one-node cluster up ($host, 2 CPUs, node $state)" ;;
  *) fail "the node did not come up (state '${state:-none}'); sinfo: $(sinfo -h -N -o '%N %T %E' 2>&1)" ;;
esac

# Waits until job $1 has left the queue; fails after $2 seconds.
wait_job() {
  local id=$1 limit=$2 t=0
  while [ -n "$(squeue -h -j "$id" -o %i 2>/dev/null)" ]; do
    [ "$t" -ge "$limit" ] && fail "job $id still queued or running after ${limit}s: $(squeue -h -j "$id" -o '%i %T %r')"
    sleep 2
    t=$((t + 2))
  done
}
# Every task of job $1 must have completed (scontrol prints one line per task of an array).
check_completed() {
  local out
  out=$(scontrol -o show job "$1") || fail "scontrol knows no job $1"
  if echo "$out" | grep -v -q 'JobState=COMPLETED'; then
    fail "job $1 did not complete: $(echo "$out" | grep -o 'JobId=[0-9]* \|ArrayTaskId=[0-9]*\|JobState=[A-Z_]*\|Reason=[^ ]*' | tr '\n' ' ')"
  fi
}

run=$tmp/run
t0=$(date +%s)
echo "slurm test: the single-process run (outside Slurm) for the comparison"
"$shimmer" detect "$clip" "${read_opts[@]}" --out "$run/single" --no-report --quiet >/dev/null

submit() {
  SHIMMER=$shimmer SBATCH_SHARD_OPTIONS="--chdir=$root --cpus-per-task=1 --mem=1G" \
    SBATCH_MERGE_OPTIONS="--chdir=$root --mem=256M" \
    deploy/slurm/submit.sh "$clip" "$run" "$n" "${read_opts[@]}" -- --compare "$run/single" --no-report
}
read -r array merge < <(submit) || fail "sbatch refused the jobs"
[ -n "${merge:-}" ] || fail "sbatch gave no job ids"
echo "slurm test: submitted the array $array (4 shards) and the merge $merge (afterok)"
wait_job "$array" 600
wait_job "$merge" 120
check_completed "$array"
check_completed "$merge"
line=$(grep '^against' "$run"/logs/merge-"$merge".out) || fail "the merge printed no comparison"
echo "slurm test: $line"
echo "$line" | grep -q 'same tracks: yes' || fail "the merged tracks are not the single-process run's"
outside=$(echo "$line" | sed -n 's/.*boxes within \([0-9.]*\) px outside the seams.*/\1/p')
at=$(echo "$line" | sed -n 's/.*px outside the seams.*, \([0-9.]*\) px at the seams.*/\1/p')
[ "$outside" = "0.00" ] && [ "$at" = "0.00" ] ||
  fail "merged boxes differ from the single run's by $outside px outside the seams, ${at:-?} px at them (expected 0)"
t1=$(date +%s)

# A shard killed before it finished (its run.json not marked finished): resubmitting the same
# array redoes that shard only.
sed -i 's/"finished": true/"finished": false/' "$run/shard-2/run.json"
grep -q '"finished": false' "$run/shard-2/run.json" || fail "could not unmark shard 2's run.json"
read -r array2 merge2 < <(submit) || fail "sbatch refused the resubmission"
wait_job "$array2" 600
wait_job "$merge2" 120
check_completed "$array2"
check_completed "$merge2"
for i in 0 1 3; do
  grep -q 'nothing to do' "$run/logs/shard-${array2}_$i.out" || fail "shard $i was redone though it had finished"
done
if grep -q 'nothing to do' "$run/logs/shard-${array2}_2.out"; then
  fail "shard 2 was skipped though it had not finished"
fi
grep -q 'same tracks: yes' "$run/logs/merge-$merge2.out" || fail "after the resubmission, the merged tracks differ"
t2=$(date +%s)
echo "slurm test: passed (first array and merge $((t1 - t0)) s with the single run; resubmission $((t2 - t1)) s, 1 of 4 shards redone)"
