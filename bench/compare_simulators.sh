#!/usr/bin/env bash
# Control steps per second of armprior's arm (rapier3d) beside the same arm in PyBullet and
# MuJoCo, measured in one run on this machine. Makes its own venv (bench/.venv) on first use.
#
#   bench/compare_simulators.sh [STEPS] [ROUNDS]
#
# Each round times every simulator once, in turn, so load on a shared machine hits them
# alike; the table reports each one's best round and its ratio to armprior's.
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-20000}
rounds=${2:-3}
venv=bench/.venv

if [[ ! -x $venv/bin/python ]]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet pybullet==3.2.7 mujoco==4.0.1 numpy==2.4.6
fi
cargo build --release --quiet --bin armprior
# The other simulators use armprior's solver iteration count (env.solver_iterations, 1).
iterations=1

results=$(mktemp)
trap 'rm -f "$results"' EXIT
for round in $(seq "$rounds"); do
    for control in torque velocity; do
        ./target/release/armprior simbench --control "$control" --steps "$steps" >>"$results"
    done
    "$venv/bin/python" bench/other_simulators.py "$steps" "$iterations" 2>/dev/null \
        | grep '^{' >>"$results"
    echo "round $round/$rounds done" >&2
done

"$venv/bin/python" - "$results" <<'PY'
import json, sys
best = {}
for line in open(sys.argv[1]):
    r = json.loads(line)
    key = (r["simulator"], r["control"])
    best[key] = max(best.get(key, 0.0), r["steps_per_second"])
print("| simulator | control | control steps/s | armprior / this |")
print("|---|---|---:|---:|")
for control in ("torque", "velocity"):
    ours = best[("armprior (rapier3d)", control)]
    for name in ("armprior (rapier3d)", "pybullet", "mujoco"):
        sps = best[(name, control)]
        print(f"| {name} | {control} | {sps:,.0f} | {ours / sps:.2f}x |")
PY
