#!/usr/bin/env bash
# PlaNet model-training steps per second of two armprior builds, alternating in one run, so a
# change to the trainer is measured side by side on a shared, noisy machine: the best and the
# median of each build's rounds, and the median of the rounds' own after/before ratios (each
# round runs the two builds back to back, so a slow spell of the machine hits both). Copy the
# build from before the change aside first:
#
#   cp target/release/armprior /tmp/armprior-before   # then change, rebuild
#   bench/ab_planet_train.sh /tmp/armprior-before target/release/armprior [STEPS] [ROUNDS]
#
# Each round runs `armprior planbench --train-only` (the [planet.train] defaults: batch 50, chunk
# 25, one libtorch thread) on a fresh model, STEPS steps (default 60), ROUNDS rounds
# (default 5). Extra `planbench` arguments may follow the rounds (e.g. --config FILE).
set -euo pipefail
before=${1:?usage: bench/ab_planet_train.sh BEFORE AFTER [STEPS] [ROUNDS] [PLANBENCH ARGS]}
after=${2:?usage: bench/ab_planet_train.sh BEFORE AFTER [STEPS] [ROUNDS] [PLANBENCH ARGS]}
steps=${3:-60}
rounds=${4:-5}
shift $(($# < 4 ? $# : 4))
results=$(mktemp)
trap 'rm -f "$results"' EXIT
for round in $(seq "$rounds"); do
    for build in before after; do
        bin=$before
        [[ $build == after ]] && bin=$after
        "$bin" planbench --train-only --train-steps "$steps" "$@" |
            python3 -c 'import json, sys; print("planet-train", sys.argv[1], json.load(sys.stdin)["steps_per_second"])' "$build" >>"$results"
    done
    echo "round $round/$rounds done" >&2
done
python3 "$(dirname "$0")/ab_summary.py" "$results" "training steps/s" 2
