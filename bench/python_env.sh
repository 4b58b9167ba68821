#!/usr/bin/env bash
# Arm-steps per second of the Python package's vector env (N = 1, 16, 256 arms) beside the
# same arm in PyBullet driven from Python, measured in one run (bench/python_env.py).
# Uses compare_simulators.sh's venv (bench/.venv, made on first use) with gymnasium and the
# armprior wheel ./scripts/setup.sh built (.deps/python-wheel) added.
#
#   bench/python_env.sh [ARM_STEPS] [ROUNDS]
set -euo pipefail
cd "$(dirname "$0")/.."
venv=bench/.venv
if [[ ! -x $venv/bin/python ]]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet pybullet==3.2.7 mujoco==4.0.1 numpy==2.4.6
fi
wheel=$(ls .deps/python-wheel/armprior-*.whl 2>/dev/null | head -1)
if [[ -z $wheel ]]; then
    echo "error: no armprior wheel in .deps/python-wheel: run ./scripts/setup.sh first" >&2
    exit 1
fi
"$venv/bin/pip" install --quiet gymnasium==1.4.0
"$venv/bin/pip" install --quiet --force-reinstall --no-deps "$wheel"
"$venv/bin/python" bench/python_env.py "${1:-20000}" "${2:-3}"
