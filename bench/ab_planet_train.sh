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
# Each round runs `armprior planbench --train-only` (the [planet] defaults: batch 50, chunk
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
            python3 -c 'import json, sys; print(sys.argv[1], json.load(sys.stdin)["steps_per_second"])' "$build" >>"$results"
    done
    echo "round $round/$rounds done" >&2
done
python3 - "$results" <<'PY'
import statistics, sys
rates = {}
for line in open(sys.argv[1]):
    build, rate = line.split()
    rates.setdefault(build, []).append(float(rate))
paired = [a / b for b, a in zip(rates["before"], rates["after"])]
print("| build | training steps/s, best | median | rounds |")
print("|---|---:|---:|---:|")
for build in ("before", "after"):
    r = rates[build]
    print(f"| {build} | {max(r):.2f} | {statistics.median(r):.2f} | {len(r)} |")
best = max(rates["after"]) / max(rates["before"])
median = statistics.median(rates["after"]) / statistics.median(rates["before"])
print(f"\nafter / before: {best:.2f}x (best), {median:.2f}x (median), "
      f"{statistics.median(paired):.2f}x (median of the rounds' ratios, "
      f"{min(paired):.2f}-{max(paired):.2f})")
PY
