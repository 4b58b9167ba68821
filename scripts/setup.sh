#!/usr/bin/env bash
# Installs what armprior's build and tests need on a fresh machine. Safe to run again.
# The Rust toolchain's crates, libtorch (for the learners) and the Python test client's venv.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v cargo >/dev/null 2>&1; then
    echo "error: cargo not found. Install Rust 1.88 or newer (https://rustup.rs), then rerun." >&2
    exit 1
fi
for component in rustfmt clippy; do
    if ! cargo "${component/rustfmt/fmt}" --version >/dev/null 2>&1; then
        rustup component add "$component"
    fi
done

# libtorch for the `learner` crate (tch 0.24 needs exactly libtorch 2.11.0), from PyPI's torch
# wheel, the only source reachable here. That wheel is the CUDA 13 build: its libtorch_cpu
# needs libcudart and libcupti at load time, so their two small wheels come along; the
# linker's --as-needed keeps the rest of CUDA out of a CPU-only binary. Unpacked into
# .deps/libtorch, which .cargo/config.toml points LIBTORCH at. The wheel's version is pinned
# exactly because no version check runs against a plain LIBTORCH folder.
TORCH_VERSION=2.11.0
CUDART_VERSION=13.0.96
CUPTI_VERSION=13.0.85
libtorch=.deps/libtorch
stamp="$libtorch/armprior-installed"
if [[ "$(cat "$stamp" 2>/dev/null)" != "torch-$TORCH_VERSION" ]]; then
    python=$(command -v python3 || true)
    if [[ -z $python ]]; then
        echo "error: python3 (with pip) is needed to fetch the libtorch wheel." >&2
        exit 1
    fi
    wheels=.deps/wheels
    mkdir -p "$wheels"
    "$python" -m pip download --quiet --no-deps --only-binary=:all: \
        --platform manylinux_2_28_x86_64 --platform manylinux_2_25_x86_64 \
        --platform manylinux_2_17_x86_64 --python-version 3.11 --implementation cp \
        -d "$wheels" "torch==$TORCH_VERSION" \
        "nvidia-cuda-runtime==$CUDART_VERSION" "nvidia-cuda-cupti==$CUPTI_VERSION"
    rm -rf "$libtorch" .deps/unpack
    mkdir -p "$libtorch" .deps/unpack
    "$python" - "$wheels" .deps/unpack <<'PY'
import pathlib, sys, zipfile
wheels, out = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
for wheel in wheels.glob("*.whl"):
    with zipfile.ZipFile(wheel) as z:
        for name in z.namelist():
            if name.startswith(("torch/lib/", "torch/include/", "torch/share/")) \
                    or (name.startswith("nvidia/") and ".so" in name):
                z.extract(name, out)
PY
    mv .deps/unpack/torch/lib .deps/unpack/torch/include .deps/unpack/torch/share "$libtorch"/
    find .deps/unpack/nvidia -name '*.so*' -exec mv {} "$libtorch/lib/" \;
    rm -rf .deps/unpack "$wheels"
    echo "torch-$TORCH_VERSION" >"$stamp"
fi

# The Python tests' venv: eclipse-zenoh, the release that speaks zenoh 1.10's protocol, and
# tensorboard, whose event reader checks the runs' tb/ files.
PYTHON_TEST_PACKAGES="eclipse-zenoh==1.10.2 tensorboard==2.21.0"
venv=.deps/venv
if [[ "$(cat "$venv/armprior-installed" 2>/dev/null)" != "$PYTHON_TEST_PACKAGES" ]]; then
    python3 -m venv --clear "$venv"
    # shellcheck disable=SC2086 # one word per package
    "$venv/bin/python" -m pip install --quiet $PYTHON_TEST_PACKAGES
    echo "$PYTHON_TEST_PACKAGES" >"$venv/armprior-installed"
fi

# Download every crate the workspace pins in Cargo.lock, so the build itself is offline.
cargo fetch --locked
echo "armprior set-up done."
