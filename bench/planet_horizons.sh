#!/usr/bin/env bash
# The horizon study of one trained PlaNet model: is the duration cost still without effect at
# decision time when the planner looks further ahead? For each horizon, `armprior eval` with no
# costs and with the duration and the energy cost at 0.1 (bench/planet_costs.sh), then one table
# with the horizon as its first column.
#
#   bench/planet_horizons.sh RUN_DIR OUT_DIR [HORIZONS, default "12 24 48"] [-- extra eval flags]
set -euo pipefail
cd "$(dirname "$0")/.."
run=$1
out=$2
horizons=${3:-12 24 48}
shift 3 || shift $#
[[ ${1:-} == -- ]] && shift
mkdir -p "$out"
for h in $horizons; do
    COSTS="duration energy" bench/planet_costs.sh "$run" "$out/h$h" 0.1 -- --horizon "$h" "$@" \
        >"$out/h$h.md"
done
first=true
for h in $horizons; do
    if $first; then
        sed -n 1p "$out/h$h.md" | sed 's/^| decision-time costs/| horizon | decision-time costs/'
        sed -n 2p "$out/h$h.md" | sed 's/^|---|/|---:|---|/'
        first=false
    fi
    tail -n +3 "$out/h$h.md" | sed "s/^| /| $h | /"
done
