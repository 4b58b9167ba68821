#!/usr/bin/env bash
# What a sweep costs against running its trials by hand: the same four trials (baseline and
# energy=0.1, seeds 1 and 2, default config at STEPS environment steps), run
#   1. by hand, one after another (`armprior train` four times),
#   2. by `armprior sweep --parallel 1`,
#   3. by hand, two at a time (two `armprior train` in the background, twice),
#   4. by `armprior sweep --parallel 2`,
# printing each one's wall seconds. Nothing else should run on the machine meanwhile.
#
#   bench/sweep_overhead.sh [STEPS] [BINARY]      (defaults: 20000, target/release/armprior)
set -euo pipefail
steps=${1:-20000}
armprior=${2:-target/release/armprior}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

trials=("none 1" "none 2" "energy=0.1 1" "energy=0.1 2")
train() { # costs seed folder
    "$armprior" train --costs "$1" --seed "$2" --steps "$steps" --out "$3" >/dev/null 2>&1
}
clock() { date +%s.%N; }
report() { awk -v what="$1" -v a="$2" -v b="$3" 'BEGIN { printf "%-34s %6.1f s\n", what, b - a }'; }

echo "4 trials of $steps steps ($armprior, $(nproc) cores)"
t0=$(clock)
for t in "${trials[@]}"; do
    read -r costs seed <<<"$t"
    train "$costs" "$seed" "$work/hand1/$costs-$seed"
done
report "by hand, one at a time" "$t0" "$(clock)"

t0=$(clock)
"$armprior" sweep --costs none,energy --weights 0.1 --seeds 1,2 --steps "$steps" \
    --parallel 1 --out "$work/sweep1" >/dev/null 2>&1
report "armprior sweep --parallel 1" "$t0" "$(clock)"

t0=$(clock)
for pair in "0 1" "2 3"; do
    read -r a b <<<"$pair"
    read -r ca sa <<<"${trials[$a]}"
    read -r cb sb <<<"${trials[$b]}"
    train "$ca" "$sa" "$work/hand2/$ca-$sa" &
    train "$cb" "$sb" "$work/hand2/$cb-$sb" &
    wait
done
report "by hand, two at a time" "$t0" "$(clock)"

t0=$(clock)
"$armprior" sweep --costs none,energy --weights 0.1 --seeds 1,2 --steps "$steps" \
    --parallel 2 --out "$work/sweep2" >/dev/null 2>&1
report "armprior sweep --parallel 2" "$t0" "$(clock)"
