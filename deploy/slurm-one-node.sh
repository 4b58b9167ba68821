#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for trying `--backend slurm` (and for
# bench/slurm_overhead.sh): munged, slurmctld and slurmd as root, every file of theirs in DIR,
# on free ports, `proctrack/linuxproc`, no accounting database. It is the cluster
# tests/slurm.rs starts for itself. Needs Debian's slurm-wlm and munge (scripts/setup.sh
# installs them as root) and nothing listening on Slurm's default ports.
#
#   deploy/slurm-one-node.sh start DIR    then: export SLURM_CONF=DIR/slurm.conf
#   deploy/slurm-one-node.sh stop DIR     cancels every job, stops the three daemons
#
# The node's size and one timing can be set (tests/slurm.rs does, to pin its cluster):
#   SLURM_ONE_NODE_CPUS       CPUs of the node (default: nproc)
#   SLURM_ONE_NODE_MEMORY_MB  its RealMemory (default: 3/4 of MemTotal)
#   SLURM_ONE_NODE_CRED_EXPIRE  munge credentials' cred_expire in s, which is also how long
#                             Slurm holds a requeued job before it runs again (slurm.conf(5);
#                             default 120)
set -euo pipefail
usage() { echo "usage: $0 start|stop DIR" >&2; exit 2; }
[[ $# -eq 2 ]] || usage
action=$1
dir=$2

stop() {
    export SLURM_CONF=$dir/slurm.conf
    scancel --full --quiet --user=root 2>/dev/null || true
    # The jobs' processes end with their cancellation; give slurmd the time to kill them.
    for _ in $(seq 100); do
        [[ -z "$(squeue -h 2>/dev/null)" ]] && break
        sleep 0.2
    done
    for pid_file in slurmd.pid slurmctld.pid munge/munged.pid; do
        [[ -f $dir/$pid_file ]] || continue
        pid=$(cat "$dir/$pid_file")
        kill "$pid" 2>/dev/null || continue
        for _ in $(seq 100); do
            kill -0 "$pid" 2>/dev/null || break
            sleep 0.1
        done
    done
}

start() {
    for program in munged slurmctld slurmd sbatch; do
        command -v "$program" >/dev/null || {
            echo "error: $program is not installed: run scripts/setup.sh as root (it installs slurm-wlm and munge)" >&2
            exit 1
        }
    done
    [[ $(id -u) -eq 0 ]] || { echo "error: the one-node cluster runs as root (SlurmUser=root)" >&2; exit 1; }
    for port in 6817 6818; do
        if (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; then
            echo "error: something listens on Slurm's default port $port (the packages' own services?)" >&2
            exit 1
        fi
    done
    if [[ -e $dir && -n "$(ls -A "$dir" 2>/dev/null)" ]]; then
        echo "error: $dir is not empty; give a new or empty folder" >&2
        exit 1
    fi
    mkdir -p "$dir"/{state,spool,munge}
    dir=$(cd "$dir" && pwd)
    local host free ctld slurmd
    host=$(hostname -s)
    # Two free ports, from the kernel's ephemeral range.
    free() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
    ctld=$(free)
    slurmd=$(free)
    head -c 1024 /dev/urandom >"$dir/munge/munge.key"
    chmod 400 "$dir/munge/munge.key"
    munged -f --key-file="$dir/munge/munge.key" --socket="$dir/munge/munge.socket" \
        --pid-file="$dir/munge/munged.pid" --log-file="$dir/munge/munged.log" \
        --seed-file="$dir/munge/munge.seed"
    local cpus memory auth
    cpus=${SLURM_ONE_NODE_CPUS:-$(nproc)}
    memory=${SLURM_ONE_NODE_MEMORY_MB:-$(($(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 * 3 / 4))}
    auth=socket=$dir/munge/munge.socket${SLURM_ONE_NODE_CRED_EXPIRE:+,cred_expire=$SLURM_ONE_NODE_CRED_EXPIRE}
    cat >"$dir/slurm.conf" <<EOF
ClusterName=armprior-one-node
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
SlurmctldPort=$ctld
SlurmdPort=$slurmd
AuthType=auth/munge
CredType=cred/munge
AuthInfo=$auth
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
ReturnToService=2
SchedulerType=sched/builtin
SchedulerParameters=sched_interval=2
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
SlurmdParameters=config_overrides
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$memory State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
    export SLURM_CONF=$dir/slurm.conf
    slurmctld -f "$SLURM_CONF"
    slurmd -f "$SLURM_CONF"
    for _ in $(seq 300); do
        if [[ $(sinfo -h -o %T 2>/dev/null) == idle* ]]; then
            echo "export SLURM_CONF=$SLURM_CONF"
            return
        fi
        sleep 0.2
    done
    echo "error: the node did not become idle within a minute (see $dir/slurmd.log)" >&2
    stop
    exit 1
}

case $action in
    start) start ;;
    stop) stop ;;
    *) usage ;;
esac
