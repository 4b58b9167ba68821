#!/usr/bin/env python3
"""Does agent B move one metric against agent A?  Seeds and grid targets, paired.

    armprior eval --policy RUN --out EVAL          # writes EVAL/episodes.csv
    bench/paired_metric.py --metric normalised_duration \\
        --a base-s0 base-s1 base-s2 --b dur-s0 dur-s1 dur-s2 [--agent NAME]

Each --a / --b argument is an `armprior eval` output folder; the i-th of --a pairs with the
i-th of --b (give them in seed order: agents of one seed share their initial weights and
evaluation episodes). Two views of B - A on the metric:

- over seeds: each folder's grid mean (the scorecard's mean), their paired differences and a
  percentile bootstrap interval of the mean difference, resampling the seed pairs as
  `armprior reproduce` does (fixed resampling seed, so a rerun prints the same interval);
- over targets: each grid target's metric averaged over the seeds, on the targets every
  folder reached, the mean difference and on how many targets B is lower, with the exact
  two-sided sign test's p-value.

Lower is better for every metric of Table 1. Standard library only.
"""

import argparse
import csv
import math
import pathlib
import random
import statistics


def episodes(folder, agent, metric):
    """{episode: (success, value)} of the evaluated agent (not the random reference row)."""
    path = pathlib.Path(folder) / "episodes.csv"
    if not path.is_file():
        raise SystemExit(f"{path}: not found; run `armprior eval --policy RUN --out {folder}`")
    with path.open() as f:
        rows = [r for r in csv.DictReader(f) if r["agent"] != "random"]
    agents = {r["agent"] for r in rows}
    name = agent or (next(iter(agents)) if len(agents) == 1 else None)
    if name is None:
        raise SystemExit(f"{path}: agents {sorted(agents)}; name one with --agent")
    if rows and metric not in rows[0]:
        raise SystemExit(f"{path}: no column {metric!r}")
    mine = [r for r in rows if r["agent"] == name]
    if not mine:
        raise SystemExit(f"{path}: no agent {name!r}; it holds {sorted(agents)}")
    if any(r[metric] == "" for r in mine):
        raise SystemExit(f"{path}: {metric} was not recorded for every episode")
    return {r["episode"]: (r["success"] == "true", float(r[metric])) for r in mine}


def sign_test(lower, n):
    """Exact two-sided binomial p-value of `lower` successes in `n` fair trials."""
    k = min(lower, n - lower)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2**n
    return min(1.0, 2 * tail)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--metric", default="normalised_duration")
    p.add_argument("--a", nargs="+", required=True, help="the reference's eval folders")
    p.add_argument("--b", nargs="+", required=True, help="the compared agent's eval folders")
    p.add_argument("--agent", help="the agent's name in episodes.csv, if there are several")
    p.add_argument("--resamples", type=int, default=10000)
    p.add_argument("--confidence", type=float, default=0.95)
    args = p.parse_args()
    if len(args.a) != len(args.b):
        raise SystemExit(f"--a has {len(args.a)} folders and --b {len(args.b)}: pair them")
    a = [episodes(f, args.agent, args.metric) for f in args.a]
    b = [episodes(f, args.agent, args.metric) for f in args.b]
    keys = sorted(a[0], key=int)
    if any(sorted(e, key=int) != keys for e in a + b):
        raise SystemExit("the folders scored different grids; evaluate them on the same one")

    def grid_mean(e):
        return statistics.fmean(v for _, v in e.values())

    ma, mb = [grid_mean(e) for e in a], [grid_mean(e) for e in b]
    diffs = [y - x for x, y in zip(ma, mb)]
    print(f"{args.metric}: B - A over {len(diffs)} seed pairs")
    for i, (x, y) in enumerate(zip(ma, mb)):
        print(f"  pair {i}: A {x:.4f}  B {y:.4f}  B - A {y - x:+.4f}")
    sd = statistics.stdev(ma) if len(ma) > 1 else float("nan")
    sdb = statistics.stdev(mb) if len(mb) > 1 else float("nan")
    print(f"  A {statistics.fmean(ma):.4f} ± {sd:.4f}, B {statistics.fmean(mb):.4f} ± {sdb:.4f}")
    rng = random.Random(0)
    boots = sorted(
        statistics.fmean(rng.choices(diffs, k=len(diffs))) for _ in range(args.resamples)
    )
    lo = boots[int((1 - args.confidence) / 2 * len(boots))]
    hi = boots[min(len(boots) - 1, int((1 + args.confidence) / 2 * len(boots)))]
    print(
        f"  mean B - A {statistics.fmean(diffs):+.4f}, "
        f"{args.confidence:.0%} bootstrap interval [{lo:+.4f}, {hi:+.4f}]"
    )

    reached = [k for k in keys if all(e[k][0] for e in a + b)]
    if not reached:
        raise SystemExit("no target was reached by every folder's agent: nothing to pair")
    per_a = {k: statistics.fmean(e[k][1] for e in a) for k in reached}
    per_b = {k: statistics.fmean(e[k][1] for e in b) for k in reached}
    lower = sum(per_b[k] < per_a[k] for k in reached)
    ties = sum(per_b[k] == per_a[k] for k in reached)
    n = len(reached) - ties
    mean_diff = statistics.fmean(per_b[k] - per_a[k] for k in reached)
    print(
        f"over the {len(reached)} of {len(keys)} targets every folder reached: "
        f"mean B - A {mean_diff:+.4f}; B lower on {lower}, higher on {n - lower}"
        f" (ties {ties}), sign test p = {sign_test(lower, n):.3g}"
    )


if __name__ == "__main__":
    main()
