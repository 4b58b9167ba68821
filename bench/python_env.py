"""Arm-steps per second from Python: armprior's vector env (N arms stepped in Rust in one
call) against the same arm in PyBullet (bench/other_simulators.py's URDF, N copies in one
world, each driven and read from Python as a PyBullet user would), at N = 1, 16 and 256.

An arm-step is one control period of one arm (0.04 s, 2 physics steps), with its
observation read back; the counts are N x the control steps of the batch. armprior's env also
computes the task reward and the five costs of every step; PyBullet's loop computes nothing
beyond the physics. Every measurement runs once per round, in turn, so load on a shared
machine hits them alike; the table gives each one's best round.

    python bench/python_env.py [ARM_STEPS] [ROUNDS]

Prints one JSON object per measurement, then a markdown table.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time

import gymnasium
import numpy as np

import armprior
import other_simulators as sims

SIZES = (1, 16, 256)
# other_simulators reads its solver iterations from its own argv[2] at import; here argv[2]
# is the rounds, so set armprior's default (env.solver_iterations = 1) explicitly.
sims.ITERATIONS = 1


def bench_armprior(n: int, control: str, arm_steps: int) -> float:
    venv = gymnasium.make_vec(armprior.ENV_ID, num_envs=n, control=control)
    batches = max(1, arm_steps // n)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(batches, n, 3))
    venv.reset(seed=0)
    start = time.perf_counter()
    for a in actions:
        venv.step(a)
    return batches * n / (time.perf_counter() - start)


def bench_pybullet(n: int, control: str, arm_steps: int) -> float:
    import pybullet as p

    client = p.connect(p.DIRECT)
    p.setGravity(0, 0, 0)
    p.setTimeStep(sims.CONTROL_PERIOD / sims.SUBSTEPS)
    p.setPhysicsEngineParameter(numSolverIterations=sims.ITERATIONS)
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
        f.write(sims.urdf())
    # Arms 3 m apart on a square lattice: no two can touch.
    side = int(np.ceil(np.sqrt(n)))
    arms = [p.loadURDF(f.name, basePosition=[3.0 * (i % side), 3.0 * (i // side), 0.0],
                       useFixedBase=True, flags=p.URDF_USE_SELF_COLLISION) for i in range(n)]
    os.unlink(f.name)
    joints = list(range(3))

    def reset(arm):
        for j in joints:
            p.resetJointState(arm, j, sims.HOME[j], 0.0)
        if control == "torque":
            p.setJointMotorControlArray(arm, joints, p.VELOCITY_CONTROL, forces=[0.0] * 3)

    for arm in arms:
        reset(arm)
    batches = max(1, arm_steps // n)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(batches, n, 3))
    start = time.perf_counter()
    for k, batch in enumerate(actions):
        if k % sims.EPISODE == 0 and k > 0:
            for arm in arms:
                reset(arm)
        for arm, a in zip(arms, batch):
            if control == "torque":
                p.setJointMotorControlArray(arm, joints, p.TORQUE_CONTROL, forces=(a * sims.TORQUE).tolist())
            else:
                p.setJointMotorControlArray(arm, joints, p.VELOCITY_CONTROL,
                                            targetVelocities=(a * sims.VELOCITY).tolist(),
                                            forces=sims.TORQUE.tolist())
        for _ in range(sims.SUBSTEPS):
            p.stepSimulation()
        for arm in arms:
            p.getJointStates(arm, joints)
    rate = batches * n / (time.perf_counter() - start)
    p.disconnect(client)
    return rate


def main():
    arm_steps = int(sys.argv[1]) if len(sys.argv) > 1 else 20000
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    best: dict[tuple, float] = {}
    for round_ in range(rounds):
        for control in ("torque", "velocity"):
            for n in SIZES:
                for name, fn in (("armprior", bench_armprior), ("pybullet", bench_pybullet)):
                    rate = fn(n, control, arm_steps)
                    print(json.dumps({"round": round_ + 1, "simulator": name, "control": control,
                                      "arms": n, "arm_steps_per_second": round(rate, 1)}), flush=True)
                    key = (name, control, n)
                    best[key] = max(best.get(key, 0.0), rate)
    print("\n| control | arms | armprior arm-steps/s | PyBullet arm-steps/s | armprior / PyBullet |")
    print("|---|---:|---:|---:|---:|")
    for control in ("torque", "velocity"):
        for n in SIZES:
            ours, theirs = best[("armprior", control, n)], best[("pybullet", control, n)]
            print(f"| {control} | {n} | {ours:,.0f} | {theirs:,.0f} | {ours / theirs:.2f}x |")


if __name__ == "__main__":
    main()
