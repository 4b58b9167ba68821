#!/usr/bin/env bash
# What the Slurm path costs against the local backend on the same machine: the same sweep
# (the baseline and energy, directness and smoothness at 0.1, on seeds 0 and 1: 8 trials of
# STEPS environment steps, default config), two at a time, first with `--backend local`, then
# with `--backend slurm` on a one-node cluster of this machine (deploy/slurm-one-node.sh).
# Prints each sweep's wall time, the trials' mean wall time in each (results.csv's
# wall_seconds: from the trial's first start to its end), and the Slurm path's cost per trial.
# Nothing else should run on the machine meanwhile; it needs root and Debian's slurm-wlm and
# munge (scripts/setup.sh).
#
#   bench/slurm_overhead.sh [STEPS] [BINARY]    (defaults: 60000, the default budget, and
#                                                $ARMPRIOR or target/release/armprior)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
steps=${1:-60000}
armprior=$(realpath "${2:-${ARMPRIOR:-target/release/armprior}}")
work=$(mktemp -d)
cluster=$work/cluster
trap '"$root/deploy/slurm-one-node.sh" stop "$cluster" >/dev/null 2>&1 || true; rm -rf "$work"' EXIT

sweep=(sweep --costs none,energy,directness,smoothness --weights 0.1 --seeds 0,1
    --steps "$steps" --parallel 2)
clock() { date +%s.%N; }
# mean and standard deviation of results.csv's wall_seconds column
walls() {
    python3 - "$1" <<'EOF'
import csv, statistics, sys
rows = list(csv.DictReader(open(sys.argv[1])))
w = [float(r["wall_seconds"]) for r in rows]
print(f"{len(w)} trials, each {statistics.mean(w):.1f} ± {statistics.stdev(w):.1f} s")
EOF
}

echo "8 trials of $steps steps, two at a time ($armprior, $(nproc) cores)"
t0=$(clock)
"$armprior" "${sweep[@]}" --out "$work/local" >"$work/local.log" 2>&1
t1=$(clock)
local_wall=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f", b - a }')
echo "local: $local_wall s; $(walls "$work/local/results.csv")"

eval "$("$root/deploy/slurm-one-node.sh" start "$cluster")"
t0=$(clock)
"$armprior" "${sweep[@]}" --backend slurm --out "$work/slurm" >"$work/slurm.log" 2>&1
t1=$(clock)
slurm_wall=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.1f", b - a }')
echo "slurm: $slurm_wall s; $(walls "$work/slurm/results.csv")"
awk -v l="$local_wall" -v s="$slurm_wall" 'BEGIN {
    # two slots run four trials each: the extra time of each trial is a quarter of the difference
    printf "slurm / local: %.3f; the Slurm path costs %.1f s a trial\n", s / l, (s - l) / 4 }'
# The same trials, trained the same way: the success rates should agree trial by trial.
python3 - "$work/local/results.csv" "$work/slurm/results.csv" <<'EOF'
import csv, sys
a, b = ({r["id"]: r["success_rate"] for r in csv.DictReader(open(p))} for p in sys.argv[1:])
same = sum(a[k] == b.get(k) for k in a)
print(f"final grid success equal in {same} of {len(a)} trials")
EOF
