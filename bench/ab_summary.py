#!/usr/bin/env python3
"""The summary of an A/B benchmark run (bench/ab_sac_update.sh, bench/ab_planet_train.sh).

    bench/ab_summary.py RESULTS UNIT DECIMALS

RESULTS holds one line per timed run, `GROUP BUILD RATE`, BUILD being `before` or `after`,
in the order the rounds ran them. Prints a table of each group's and build's best and median
rate, then for each group the after/before ratio of the bests, of the medians, and the median
(and range) of the rounds' own ratios: each round runs both builds back to back, so a slow
spell of a shared machine hits both, and the paired ratio is the figure to quote.
"""
import statistics
import sys

path, unit, decimals = sys.argv[1], sys.argv[2], int(sys.argv[3])
rates = {}
for line in open(path):
    group, build, rate = line.split()
    rates.setdefault(group, {}).setdefault(build, []).append(float(rate))
print(f"| group | build | {unit}, best | median | rounds |")
print("|---|---|---:|---:|---:|")
for group, builds in rates.items():
    for build in ("before", "after"):
        r = builds[build]
        print(f"| {group} | {build} | {max(r):.{decimals}f} | {statistics.median(r):.{decimals}f} | {len(r)} |")
print()
for group, builds in rates.items():
    b, a = builds["before"], builds["after"]
    paired = [x / y for y, x in zip(b, a)]
    print(f"{group}: after / before {max(a) / max(b):.2f}x (best), "
          f"{statistics.median(a) / statistics.median(b):.2f}x (median), "
          f"{statistics.median(paired):.2f}x (median of the rounds' ratios, "
          f"{min(paired):.2f}-{max(paired):.2f})")
