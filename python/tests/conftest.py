"""Shared fixtures: the armprior command line (for the files it writes, which the Python
package must agree with) and the repository's root."""

from __future__ import annotations

import os
import pathlib
import shutil
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def armprior_bin() -> str:
    """The armprior binary: $ARMPRIOR_BIN (tests/python.rs sets it to the binary under
    test), else a release or debug build in target/, else `armprior` on the PATH."""
    candidates = [os.environ.get("ARMPRIOR_BIN")]
    candidates += [str(ROOT / "target" / p / "armprior") for p in ("release", "debug")]
    candidates.append(shutil.which("armprior"))
    for candidate in candidates:
        if candidate and os.access(candidate, os.X_OK):
            return candidate
    pytest.fail("no armprior binary: set ARMPRIOR_BIN, or cargo build --release")


@pytest.fixture(scope="session")
def run_cli(armprior_bin):
    def run(*args: str) -> subprocess.CompletedProcess:
        done = subprocess.run([armprior_bin, *args], capture_output=True, text=True)
        if done.returncode != 0:
            pytest.fail(f"armprior {' '.join(args)} failed:\n{done.stderr}")
        return done

    return run
