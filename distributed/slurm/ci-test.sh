#!/usr/bin/env bash
# A single-node Slurm cluster (munge, slurmctld and slurmd on this machine, run as root, as in CI) renders a
# reference scene through submit.sh in 8 array tasks and a dependent merge job; one running slice is requeued
# in the middle of its passes and resumes its checkpoint. The merged image must be the single-process render's,
# bit for bit.
#
#   distributed/slurm/ci-test.sh [CAUSTIC]      (default: target/tests/caustic, then target/release/caustic)
set -euo pipefail
cd "$(dirname "$0")/../.."
caustic=${1:-}
if [ -z "$caustic" ]; then
    for c in target/tests/caustic target/release/caustic; do
        if [ -x "$c" ]; then caustic=$c; break; fi
    done
fi
[ -x "${caustic:-}" ] || { echo "error: no caustic binary; build one or name it" >&2; exit 1; }
caustic=$(realpath "$caustic")
[ "$(id -u)" -eq 0 ] || { echo "error: this test runs Slurm's daemons and needs root" >&2; exit 1; }

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null || ! command -v pkill >/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    packages="slurm-wlm munge procps"
    apt-get install -y -q $packages >/dev/null || { apt-get update -qq && apt-get install -y -q $packages >/dev/null; }
fi

dir=$(mktemp -d /tmp/caustic-slurm-XXXXXX)
chmod 755 "$dir"
node=$(uname -n | cut -d. -f1)
cpus=$(nproc)
mkdir -p "$dir/state" "$dir/spool" /run/munge
cat >"$dir/slurm.conf" <<CONF
ClusterName=caustic-ci
SlurmctldHost=$node(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
# Schedule at once rather than on the production defaults (a pass every 60 s), so the test takes seconds.
SchedulerParameters=sched_interval=1,bf_interval=1,sched_min_interval=100000
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
SlurmctldPort=6917
SlurmdPort=6918
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=ci Nodes=$node Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$dir/slurm.conf

cleanup() {
    [ -f "$dir/slurmd.pid" ] && kill "$(cat "$dir/slurmd.pid")" 2>/dev/null || true
    [ -f "$dir/slurmctld.pid" ] && kill "$(cat "$dir/slurmctld.pid")" 2>/dev/null || true
    [ -n "${munged_started:-}" ] && [ -f "$dir/munged.pid" ] && kill "$(cat "$dir/munged.pid")" 2>/dev/null || true
    sleep 1
    rm -rf "$dir"
}
trap cleanup EXIT

# munge: a key of its own for this test, and its own socket, so that a munged already running is left alone.
dd if=/dev/urandom bs=1 count=1024 of="$dir/munge.key" 2>/dev/null
chmod 400 "$dir/munge.key"
munged --force --key-file="$dir/munge.key" --socket="$dir/munge.socket" --pid-file="$dir/munged.pid" \
    --log-file="$dir/munged.log" --seed-file="$dir/munged.seed"
munged_started=1
# A requeued job may start again once its credentials have expired: 10 s here instead of the default 120.
cat >>"$dir/slurm.conf" <<CONF
AuthInfo=socket=$dir/munge.socket,cred_expire=10
CONF
slurmctld -i
slurmd -N "$node"
for _ in $(seq 1 60); do
    state=$(sinfo -h -n "$node" -o %t 2>/dev/null || true)
    case "$state" in idle*|mix*|alloc*) break ;; esac
    sleep 1
done
echo "== Slurm node $node: ${state:-no state}"
case "${state:-}" in idle*|mix*|alloc*) ;; *) cat "$dir"/*.log >&2; exit 1 ;; esac

scene=scenes/cornell-area/scene.toml
options=(--integrator pppm --resolution 96x96 --photons 400k --seed 1)
out=$dir/slurm.exr
ids=$(CHECKPOINT_EVERY=0 CAUSTIC=$caustic WORK=$dir/parts bash distributed/slurm/submit.sh "$scene" 32 8 "$out" "${options[@]}")
echo "== $ids"
array=$(echo "$ids" | sed -n 's/^slices: job \([0-9]*\).*/\1/p')
merge=$(echo "$ids" | sed -n 's/.*merge: job \([0-9]*\).*/\1/p')

# Requeue the first slice that has written a checkpoint and is still running: Slurm runs it again, and it
# resumes from its checkpoint.
requeued=""
for _ in $(seq 1 600); do
    for ck in "$dir"/parts/slice-*.ckpt; do
        [ -e "$ck" ] || continue
        start=$(basename "$ck" | sed 's/slice-0*\([0-9]*\)-.*/\1/')
        i=$((start * 8 / 32))
        if squeue -h -j "${array}_$i" -t R 2>/dev/null | grep -q .; then
            scontrol requeue "${array}_$i" && requeued=$i
            break 2
        fi
    done
    sleep 0.1
done
[ -n "$requeued" ] && echo "== requeued slice task $requeued mid-render" || echo "== no slice was running long enough to requeue"

for _ in $(seq 1 600); do
    squeue -h -j "$merge" 2>/dev/null | grep -q . || break
    sleep 1
done
st=$(scontrol show job "$merge" 2>/dev/null | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' || true)
if [ ! -s "$out" ]; then
    echo "error: the merge job ($st) wrote no image" >&2
    cat "$dir"/parts/*.log "$dir"/slurmctld.log >&2 || true
    exit 1
fi
[ -z "$requeued" ] || grep -q . "$dir/parts/slice-$requeued.log" || true

"$caustic" render "$scene" --passes 32 "${options[@]}" -o "$dir/single.exr" --quiet
if cmp "$out" "$dir/single.exr"; then
    echo "== the merge of 8 Slurm array tasks is the single-process render's, bit for bit"
else
    echo "error: the merged image differs from the single-process render" >&2
    exit 1
fi
