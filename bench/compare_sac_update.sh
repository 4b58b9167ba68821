#!/usr/bin/env bash
# SAC gradient updates per second: armprior's learner (tch), both variants (`sac`, the
# paper's, and `crossq`), beside the paper's update in PyTorch from Python, same networks,
# batch and thread count, measured in one run, rounds interleaved; the best of the rounds.
# Makes its own venv (bench/.venv-torch, torch 2.11.0 from PyPI) on first use.
#
#   bench/compare_sac_update.sh [UPDATES] [ROUNDS]
#
# ARMPRIOR=/tmp/armprior: time that binary, with no cargo build (a copy a rebuild leaves alone).
set -euo pipefail
cd "$(dirname "$0")/.."
updates=${1:-2000}
rounds=${2:-3}
venv=bench/.venv-torch
if [[ ! -x $venv/bin/python ]]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet torch==2.11.0 numpy==2.4.6
fi
[[ -n ${ARMPRIOR:-} ]] || cargo build --release --quiet --bin armprior
bin=${ARMPRIOR:-./target/release/armprior}
# The defaults of [sac] and [train]: batch 256, hidden 128, one intra-op thread.
batch=256 hidden=128 threads=1
results=$(mktemp)
trap 'rm -f "$results"' EXIT
for round in $(seq "$rounds"); do
    "$bin" sacbench --updates "$updates" --sac-variant sac >>"$results"
    "$bin" sacbench --updates "$updates" --sac-variant crossq >>"$results"
    "$venv/bin/python" bench/sac_update_pytorch.py "$updates" "$batch" "$hidden" "$threads" >>"$results"
    echo "round $round/$rounds done" >&2
done
"$venv/bin/python" - "$results" <<'PY'
import json, sys
best = {}
for line in open(sys.argv[1]):
    r = json.loads(line)
    best[r["implementation"]] = max(best.get(r["implementation"], 0.0), r["updates_per_second"])
torch = best["pytorch (python)"]
print("| implementation | updates/s | against PyTorch |")
print("|---|---:|---:|")
for name, ups in best.items():
    print(f"| {name} | {ups:,.0f} | {ups / torch:.2f}x |")
PY
