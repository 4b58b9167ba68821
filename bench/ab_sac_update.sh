#!/usr/bin/env bash
# SAC gradient updates per second of two armprior builds, both variants, alternating in one
# run, so a change to the update is measured side by side on a shared, noisy machine: the best
# and the median of each build's rounds, and the median of the rounds' own after/before ratios
# (each round runs the two builds back to back, so a slow spell of the machine hits both).
# Copy the build from before the change aside first:
#
#   cp target/release/armprior /tmp/armprior-before   # then change, rebuild
#   bench/ab_sac_update.sh /tmp/armprior-before target/release/armprior [UPDATES] [ROUNDS]
#
# Each round runs `armprior sacbench --updates UPDATES` (default 2000; the [sac] defaults:
# batch 256, 2x128 networks, one libtorch thread) for `sac` and `crossq`, ROUNDS rounds
# (default 5).
set -euo pipefail
before=${1:?usage: bench/ab_sac_update.sh BEFORE AFTER [UPDATES] [ROUNDS]}
after=${2:?usage: bench/ab_sac_update.sh BEFORE AFTER [UPDATES] [ROUNDS]}
updates=${3:-2000}
rounds=${4:-5}
results=$(mktemp)
trap 'rm -f "$results"' EXIT
for round in $(seq "$rounds"); do
    for variant in sac crossq; do
        for build in before after; do
            bin=$before
            [[ $build == after ]] && bin=$after
            "$bin" sacbench --updates "$updates" --sac-variant "$variant" |
                python3 -c 'import json, sys; print(sys.argv[1], sys.argv[2], json.load(sys.stdin)["updates_per_second"])' \
                    "$variant" "$build" >>"$results"
        done
    done
    echo "round $round/$rounds done" >&2
done
python3 "$(dirname "$0")/ab_summary.py" "$results" updates/s 0
