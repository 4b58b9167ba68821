#!/usr/bin/env bash
# PlaNet model-training steps per second of one armprior build under two configs, alternating
# in one run (bench/ab_planet_train.sh with a wrapper for each config), for a setting of the
# trainer such as `planet.train.threads`:
#
#   bench/ab_planet_train_configs.sh target/release/armprior A.toml B.toml [STEPS] [ROUNDS]
#
# "before" is A, "after" is B; the table and the median of the rounds' B/A ratios are
# ab_planet_train.sh's.
set -euo pipefail
usage="usage: bench/ab_planet_train_configs.sh BIN A.toml B.toml [STEPS] [ROUNDS]"
bin=$(realpath "${1:?$usage}")
a=$(realpath "${2:?$usage}")
b=$(realpath "${3:?$usage}")
wrappers=$(mktemp -d)
trap 'rm -rf "$wrappers"' EXIT
for side in a b; do
    config=$a
    [[ $side == b ]] && config=$b
    printf '#!/bin/sh\nexec "%s" "$@" --config "%s"\n' "$bin" "$config" >"$wrappers/$side"
    chmod +x "$wrappers/$side"
done
"$(dirname "$0")/ab_planet_train.sh" "$wrappers/a" "$wrappers/b" "${@:4}"
