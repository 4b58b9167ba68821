#!/usr/bin/env bash
# The planner's settings at evaluation time, on one trained PlaNet model: `armprior eval
# --policy RUN` once per variant, each with RUN's own config.toml but for the PlaNet fields
# (`[planet.search]`, `[planet.objective]`, ...) the variant names, then one Markdown row per
# variant (means over the grid, and the [min, max] of the velocity peaks). Evaluations run one
# after another on 2 workers.
#
#   bench/planet_knobs.sh RUN_DIR OUT_DIR VARIANT...
#   VARIANT is NAME or NAME:FIELD=VALUE,FIELD=VALUE, e.g.
#   bench/planet_knobs.sh runs/p0 out/knobs base beta4:noise_beta=4.0 top8:top_k=8
#   SEED=1 bench/planet_knobs.sh ...   # the evaluation's seed (its planner noise), default 0
#   GRID=1x8 bench/planet_knobs.sh ... # the test targets (`eval --grid`), default the run's grid
#
# Over several evaluation seeds, one OUT_DIR per seed, then bench/planet_seeds.py for the mean
# and [min, max] of each metric and the effort per reach:
#   for s in 0 1 2; do SEED=$s bench/planet_knobs.sh RUN out/s$s base top8:top_k=8; done
#   python3 bench/planet_seeds.py out base top8
#
# The model and its world are the run's; only the search changes. A variant whose
# scorecard is already in OUT_DIR is kept, so an interrupted table resumes.
set -euo pipefail
cd "$(dirname "$0")/.."
run=$1
out=$2
shift 2
bin=${ARMPRIOR:-./target/release/armprior}   # ARMPRIOR=/tmp/armprior: a copy a rebuild leaves alone
[ -x "$bin" ] || { echo "build first: cargo build --release" >&2; exit 1; }
mkdir -p "$out"
names=()
for variant in "$@"; do
    name=${variant%%:*}
    fields=${variant#"$name"}
    fields=${fields#:}
    names+=("$name")
    [ -f "$out/$name/scorecard.json" ] && continue
    python3 - "$run/config.toml" "$out/$name.toml" "$fields" <<'PY'
import sys
source, target, fields = sys.argv[1:]
lines = open(source).read().split("\n")
# The field in whichever [planet...] table holds it: [planet.search] and its siblings since
# config version 3, the flat [planet] of a run saved before.
section = ""
where = {}
for i, line in enumerate(lines):
    if line.startswith("["):
        section = line.strip("[] ")
    elif section.split(".")[0] == "planet" and "=" in line:
        where.setdefault(line.split("=")[0].strip(), i)
for pair in filter(None, fields.split(",")):
    key, value = pair.split("=", 1)
    if key not in where:
        sys.exit(f"{source} has no PlaNet field {key!r} in its [planet...] tables")
    lines[where[key]] = f"{key} = {value}"
open(target, "w").write("\n".join(lines))
PY
    "$bin" eval --policy "$run" --config "$out/$name.toml" --workers 2 --seed "${SEED:-0}" \
        ${GRID:+--grid "$GRID"} --out "$out/$name" \
        >"$out/$name.log" 2>&1
    echo "done $name" >&2
done
python3 - "$out" "${names[@]}" <<'PY'
import json, sys
out, names = sys.argv[1], sys.argv[2:]
print("| variant | success | norm. duration | norm. path length | velocity peaks [min, max] | SPARC | control mean |")
print("|---|---:|---:|---:|---:|---:|---:|")
for name in names:
    row = json.load(open(f"{out}/{name}/scorecard.json"))["rows"][1]
    m = row["metrics"]
    peaks = m["velocity_peaks"]
    print(f"| {name} | {100 * row['success_rate']:.1f}% | {m['normalised_duration']['mean']:.2f} "
          f"| {m['normalised_path_length']['mean']:.2f} "
          f"| {peaks['mean']:.2f} [{peaks['min']:.0f}, {peaks['max']:.0f}] "
          f"| {m['spectral_arc_length']['mean']:.2f} | {m['control_mean']['mean']:.3f} |")
PY
