"""Stable-Baselines3's SAC on armprior's reach with a human-prior cost in the reward, scored on
armprior's test grid into the same Table 1 as an armprior-trained baseline.

    pip install ./python stable-baselines3        # SB3 brings PyTorch
    armprior train --out runs/sac-torque-none-seed0   # armprior's baseline, about 4 minutes
    python python/examples/sb3_sac.py --steps 60000 --baseline runs/sac-torque-none-seed0

Prints the scored rows (the SB3 agent, armprior's baseline, random, human) as a markdown
table of success and the mean of five metrics, and how long training took.
"""

from __future__ import annotations

import argparse
import time

import gymnasium
from stable_baselines3 import SAC

import armprior

METRICS = ("normalised_duration", "normalised_path_length", "velocity_peaks",
           "spectral_arc_length", "control_mean")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=60000, help="SB3 training steps (default 60000)")
    parser.add_argument("--costs", default="energy=0.1", help="cost weights (default energy=0.1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--baseline", help="an armprior SAC run folder to score beside it")
    parser.add_argument("--threads", type=int, help="PyTorch's threads (default: its own)")
    args = parser.parse_args()
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)

    env = gymnasium.make(armprior.ENV_ID, costs=args.costs)
    model = SAC("MlpPolicy", env, seed=args.seed, verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    minutes = (time.perf_counter() - start) / 60

    name = f"sb3 sac ({args.costs})"
    card = armprior.evaluate(lambda obs: model.predict(obs, deterministic=True)[0], name=name)
    rows = card["rows"]
    if args.baseline:
        # After the human row and the SB3 agent: the baseline (its own scorecard row 1).
        rows.insert(2, armprior.evaluate(armprior.load_policy(args.baseline), with_random=False)["rows"][1])

    print(f"SB3 SAC, {args.steps} steps with {args.costs}, seed {args.seed}: {minutes:.1f} min to train\n")
    print("| agent | success | " + " | ".join(METRICS) + " |")
    print("|---|---:|" + "---:|" * len(METRICS))
    for row in rows:
        success = "" if row["success_rate"] is None else f"{row['success_rate']:.0%}"
        cells = []
        for metric in METRICS:
            stat = row["metrics"].get(metric)
            cells.append("" if stat is None else f"{stat['mean']:.3g}")
        print(f"| {row['agent']} | {success} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
