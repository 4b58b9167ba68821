"""The variants of bench/planet_knobs.sh over several evaluation seeds: per variant, the mean and
[min, max] over the seeds of each scorecard mean, and the effort of a reach.

    python3 bench/planet_seeds.py OUT VARIANT...

OUT holds one planet_knobs.sh folder per evaluation seed, named s0, s1, ...; a variant missing
from a seed's folder is left out of that seed. The effort of an episode is sum_t |a_t|, its
control mean (SPEC.md: mean_t |a_t|) times its steps: a planner that reaches sooner may push
harder per step and still spend less on the reach. It is given over every episode and over the
reached ones alone, from the episodes.csv of each evaluation.
"""

import csv
import json
import statistics
import sys
from pathlib import Path

COLUMNS = [
    ("normalised_duration", "norm. duration"),
    ("normalised_path_length", "norm. path length"),
    ("distance_to_direct_path", "dist. to direct path (m)"),
    ("velocity_peaks", "velocity peaks"),
    ("spectral_arc_length", "SPARC"),
    ("control_mean", "control mean"),
]


def spread(values, fmt):
    return f"{fmt(statistics.mean(values))} [{fmt(min(values))}, {fmt(max(values))}]"


def main():
    out, names = Path(sys.argv[1]), sys.argv[2:]
    seeds = sorted(out.glob("s[0-9]*"), key=lambda p: int(p.name[1:]))
    head = ["variant", "eval seeds", "episodes", "success"] + [c[1] for c in COLUMNS]
    head += ["effort per episode", "effort per reached episode"]
    print("| " + " | ".join(head) + " |")
    print("|---|---|" + "---:|" * (len(head) - 2))
    for name in names:
        used = [s for s in seeds if (s / name / "scorecard.json").is_file()]
        if not used:
            sys.exit(f"{name}: no {name}/scorecard.json in any of {out}/s0, s1, ...")
        rows = [json.load(open(s / name / "scorecard.json"))["rows"][1] for s in used]
        episodes = [
            e
            for s in used
            for e in csv.DictReader(open(s / name / "episodes.csv"))
            if e["agent"] == rows[0]["agent"]
        ]
        effort = [float(e["control_mean"]) * int(e["steps"]) for e in episodes]
        reached = [x for x, e in zip(effort, episodes) if e["success"] == "true"]
        cells = [
            name,
            ", ".join(s.name[1:] for s in used),
            str(len(episodes)),
            spread([100 * r["success_rate"] for r in rows], lambda v: f"{v:.0f}%"),
        ]
        cells += [
            spread([r["metrics"][key]["mean"] for r in rows], lambda v: f"{v:.3g}")
            for key, _ in COLUMNS
        ]
        cells.append(f"{statistics.mean(effort):.1f}")
        cells.append(f"{statistics.mean(reached):.1f}" if reached else "-")
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
