#!/usr/bin/env python3
"""Where a PlaNet evaluation's velocity peaks happen: per episode of an `armprior eval --out
DIR` folder, its steps, its speed peaks and the hand's distance to the target at each, then
the reaches over LONG steps (default 25) against the rest: how many peaks each holds, and the
share of steps (after the first 5) with joint 3 at rest, |qd3| < 0.02 rad/s, the sign of it
held against its stop.

    bench/planet_long_reaches.py EVAL_DIR [LONG]
"""
import csv
import glob
import math
import os
import statistics
import sys

folder = sys.argv[1]
long_steps = int(sys.argv[2]) if len(sys.argv) > 2 else 25
episodes = {
    int(row["episode"]): row
    for row in csv.DictReader(open(os.path.join(folder, "episodes.csv")))
    if row["agent"].startswith("planet")
}
groups = {"long": [], "short": []}
for index, episode in sorted(episodes.items()):
    [path] = glob.glob(os.path.join(folder, "trajectories", f"planet*_{index:03}.csv"))
    frames = list(csv.DictReader(open(path)))
    tx, ty = float(episode["target_x"]), float(episode["target_y"])
    distance = [math.hypot(float(f["x"]) - tx, float(f["y"]) - ty) for f in frames]
    speed = [math.hypot(float(f["vx"]), float(f["vy"])) for f in frames]
    peaks = [k for k in range(1, len(speed) - 1) if speed[k - 1] < speed[k] >= speed[k + 1]]
    body = frames[5:]
    at_rest = sum(abs(float(f["qd3"])) < 0.02 for f in body) / max(1, len(body))
    within = next((k for k, d in enumerate(distance) if d < 0.10), None)
    steps = int(episode["steps"])
    groups["long" if steps > long_steps else "short"].append((len(peaks), at_rest))
    print(
        f"episode {index:2}: {steps:2} steps, success {episode['success']}, "
        f"{len(peaks):2} peaks, first within 10 cm at step {within}, "
        f"joint 3 at rest {at_rest:.0%}, distance at the peaks (m) "
        + " ".join(f"{distance[k]:.2f}" for k in peaks)
    )
for name, rows in groups.items():
    if rows:
        print(
            f"{name} reaches ({'over' if name == 'long' else 'at most'} {long_steps} steps): "
            f"{len(rows)}, "
            f"{sum(p for p, _ in rows)} peaks in all, joint 3 at rest on "
            f"{statistics.mean(r for _, r in rows):.1%} of their steps on average"
        )
