#!/usr/bin/env python3
"""The discounted return a scored policy earns under a reward of your choosing.

    armprior eval --policy RUN --out EVAL        # writes EVAL/trajectories/*.csv
    bench/return_under_costs.py EVAL --costs directness=0.1 [--gamma 0.98] [--per-target]

Recomputes, from each recorded trajectory of the trained agent, SPEC.md's reward
r_t = r_task_t - sum_cost w_cost r_cost_t for the costs named (duration, directness, energy,
smoothness, continuity) and sums it discounted by gamma, the sum SAC maximises. It answers
"which of these policies does this reward prefer?", e.g. whether a slow agent that times out
on far targets is a failure of the learner or what the reward asks for.

The grid targets are rebuilt as `evaluator/src/grid.rs` lays them out, from EVAL/config.toml;
an explicit `eval.targets` list is not supported. The smoothness and continuity costs read
velocities from the CSV (hand velocity and joint velocities), as the environment does.
Standard library only, so it runs without the bench venv.
"""

import argparse
import csv
import math
import pathlib
import re
import statistics
import tomllib


def loss(x, b):
    """SPEC.md's L(x, 0, b)."""
    return (x / b) ** 2 if x <= b else 1.0


def grid(cfg):
    env, ev = cfg["env"], cfg["eval"]
    if ev.get("targets"):
        raise SystemExit("explicit eval.targets are not supported; use a RINGSxSECTORS grid")
    reach = sum(env["link_lengths"])
    r_in, r_out = (f * reach for f in env["target_radius_fraction"])
    a0, a1 = (math.radians(a) for a in env["target_angle_deg"])
    rings, sectors = ev["rings"], ev["sectors"]
    out = []
    for i in range(rings):
        r = r_in + (r_out - r_in) * (i + 0.5) / rings
        for j in range(sectors):
            a = a0 + (a1 - a0) * (j + 0.5) / sectors
            out.append((r * math.cos(a), r * math.sin(a)))
    return out


def episode_return(rows, target, weights, env, gamma):
    """The discounted return, and its task and cost parts (return = task - cost)."""
    d = env["target_tolerance"]
    dv = env["velocity_tolerance"]
    dq = env.get("joint_velocity_tolerance", 0.5)
    steps, dt = env["episode_steps"], env["control_period"]
    x0 = (rows[0]["x"], rows[0]["y"])
    line = (target[0] - x0[0], target[1] - x0[1])
    length = math.hypot(*line)
    initial = length
    task_sum, cost_sum, factor = 0.0, 0.0, 1.0
    for t in range(1, len(rows)):
        prev, cur = rows[t - 1], rows[t]
        dist_prev = math.hypot(prev["x"] - target[0], prev["y"] - target[1])
        dist = math.hypot(cur["x"] - target[0], cur["y"] - target[1])
        task = (dist_prev - max(dist, d)) / (initial - d)
        rel = (cur["x"] - x0[0], cur["y"] - x0[1])
        off = abs(rel[0] * line[1] - rel[1] * line[0]) / length
        a = math.sqrt(sum(cur[f"a{j}"] ** 2 for j in (1, 2, 3)))
        dvel = math.hypot(cur["vx"] - prev["vx"], cur["vy"] - prev["vy"])
        dqd = sum(abs(cur[f"qd{j}"] - prev[f"qd{j}"]) for j in (1, 2, 3))
        costs = {
            "duration": loss(t * dt, steps * dt),
            "energy": loss(a, 1.0),
            "directness": loss(off, d),
            "smoothness": loss(dvel, dv),
            "continuity": loss(dqd, 3 * dq),
        }
        task_sum += factor * task
        cost_sum += factor * sum(w * costs[k] for k, w in weights.items())
        factor *= gamma
    return task_sum - cost_sum, task_sum, cost_sum


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("evals", nargs="+", type=pathlib.Path, help="folders of `armprior eval`")
    p.add_argument("--costs", default="none", help="NAME=W,... or none")
    p.add_argument("--gamma", type=float, default=None, help="default: the eval's sac.gamma")
    p.add_argument(
        "--per-target",
        action="store_true",
        help="also a line per episode: target, success, steps, return = task - cost",
    )
    args = p.parse_args()
    weights = {}
    if args.costs != "none":
        for item in args.costs.split(","):
            name, w = item.split("=")
            weights[name.strip()] = float(w)
    for folder in args.evals:
        cfg = tomllib.loads((folder / "config.toml").read_text())
        gamma = args.gamma if args.gamma is not None else cfg["sac"]["gamma"]
        targets = grid(cfg)
        home = None
        returns, successes = [], 0
        files = sorted(
            f for f in (folder / "trajectories").glob("*.csv") if not f.name.startswith("random_")
        )
        # The grid drops targets closer than 2 d_target to the home position (grid.rs).
        for f in files:
            with f.open() as fh:
                rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]
            if home is None:
                home = (rows[0]["x"], rows[0]["y"])
                d = cfg["env"]["target_tolerance"]
                targets = [t for t in targets if math.dist(t, home) >= 2 * d]
            index = int(re.search(r"_(\d+)\.csv$", f.name).group(1))
            target = targets[index]
            end = (rows[-1]["x"], rows[-1]["y"])
            success = math.dist(end, target) <= cfg["env"]["target_tolerance"]
            successes += success
            total, task, cost = episode_return(rows, target, weights, cfg["env"], gamma)
            returns.append(total)
            if args.per_target:
                radius = math.hypot(*target)
                angle = math.degrees(math.atan2(target[1], target[0]))
                print(
                    f"  target {index:2d} (r {radius:.2f} m, {angle:6.1f} deg): "
                    f"{'reached' if success else 'missed '} in {len(rows) - 1:2d} steps, "
                    f"return {total:7.4f} = task {task:.4f} - cost {cost:.4f}"
                )
        print(
            f"{folder}: {len(returns)} episodes, {successes} successful, discounted return "
            f"under {args.costs} (gamma {gamma}): mean {statistics.mean(returns):.4f}, "
            f"min {min(returns):.4f}"
        )


if __name__ == "__main__":
    main()
