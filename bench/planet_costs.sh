#!/usr/bin/env bash
# The decision-time cost table of one trained PlaNet model: `armprior eval --policy RUN` with
# no costs and with each of the five costs alone at each weight, two evaluations at a time,
# then one Markdown row per setting (means over the grid) in the README's column order. Each
# evaluation runs on one thread (--workers 1), two side by side.
#
#   bench/planet_costs.sh RUN_DIR OUT_DIR [WEIGHTS] [-- extra eval flags, e.g. --planner cem]
#   COSTS="duration energy" bench/planet_costs.sh ...   # only these costs (default all five)
set -euo pipefail
cd "$(dirname "$0")/.."
run=$1
out=$2
weights=${3:-0.1 0.5}
shift 3 || shift $#
[[ ${1:-} == -- ]] && shift
# ARMPRIOR=/tmp/armprior: a copy a rebuild leaves alone (and no build: the table keeps one binary)
[[ -n ${ARMPRIOR:-} ]] || cargo build --release --quiet --bin armprior
bin=${ARMPRIOR:-./target/release/armprior}
mkdir -p "$out"
settings=(none)
for w in $weights; do
    for cost in ${COSTS:-duration energy directness smoothness continuity}; do
        settings+=("$cost=$w")
    done
done
# A setting whose scorecard is already there is kept, so an interrupted table resumes.
printf '%s\n' "${settings[@]}" | xargs -P 2 -I{} sh -c \
    "[ -f '$out/{}/scorecard.json' ] || { $bin eval --policy '$run' --costs '{}' --out '$out/{}' --workers 1 $* >'$out/{}.log' 2>&1 && echo 'done {}' >&2; }"
python3 - "$out" "${settings[@]}" <<'PY'
import json, sys
out, settings = sys.argv[1], sys.argv[2:]
names = ["normalised_duration", "distance_to_direct_path", "normalised_path_length",
         "velocity_variation", "velocity_peaks", "spectral_arc_length", "joint_variation",
         "control_mean", "control_variation"]
print("| decision-time costs | success | norm. duration | dist. to direct path (m) | norm. path length "
      "| velocity variation | velocity peaks | SPARC | joint variation | control mean | control variation |")
print("|---|---:|" + "---:|" * len(names))
for s in settings:
    card = json.load(open(f"{out}/{s}/scorecard.json"))
    row = next(r for r in card["rows"] if r["agent"].startswith("planet"))
    cells = [f"{row['metrics'][n]['mean']:.3g}" if row["metrics"].get(n) else "" for n in names]
    print(f"| PlaNet {s} | {100 * row['success_rate']:.0f}% | " + " | ".join(cells) + " |")
PY
