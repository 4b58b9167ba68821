#!/usr/bin/env bash
# PlaNet model-training steps per second: armprior's trainer (tch) beside the same step in
# PyTorch from Python (bench/planet_train_pytorch.py): same model, loss, optimiser, batch,
# chunk and thread count, alternating in one run. Uses bench/.venv-torch (made on first use).
#
#   bench/compare_planet_train.sh [STEPS] [ROUNDS] [CHUNK]
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-30}
rounds=${2:-3}
chunk=${3:-50}
venv=bench/.venv-torch
if [[ ! -x $venv/bin/python ]]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet torch==2.11.0 numpy==2.4.6
fi
# The dev build: its planner, common and every dependency are optimised (Cargo.toml), and
# the training step is libtorch's work either way.
cargo build --quiet --bin armprior
config=$(mktemp --suffix=.toml)
results=$(mktemp)
trap 'rm -f "$results" "$config"' EXIT
printf '[planet.train]\nchunk_length = %s\n' "$chunk" >"$config"
# The [planet.train] defaults otherwise: batch 50; one intra-op thread ([train] torch_threads).
for round in $(seq "$rounds"); do
    ./target/debug/armprior planbench --train-only --train-steps "$steps" --config "$config" >>"$results"
    "$venv/bin/python" bench/planet_train_pytorch.py "$steps" 50 "$chunk" 1 >>"$results"
    echo "round $round/$rounds done" >&2
done
"$venv/bin/python" - "$results" <<'PY'
import json, sys
best = {}
for line in open(sys.argv[1]):
    r = json.loads(line)
    best[r["implementation"]] = max(best.get(r["implementation"], 0.0), r["steps_per_second"])
ours = best["armprior (tch)"]
print("| implementation | training steps/s | armprior / this |")
print("|---|---:|---:|")
for name, sps in best.items():
    print(f"| {name} | {sps:,.2f} | {ours / sps:.2f}x |")
PY
