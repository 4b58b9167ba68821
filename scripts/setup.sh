#!/usr/bin/env bash
# Installs what armprior's build and tests need on a fresh machine. Safe to run again.
# The Rust toolchain's crates, libtorch (for the learners) and the Python test client's venv.
#   --cuda   also the CUDA libraries libtorch loads on an NVIDIA GPU (about 3 GB from the same
#            PyPI wheels; off by default, so a CPU machine downloads nothing extra)
set -euo pipefail
cd "$(dirname "$0")/.."

cuda=false
for arg in "$@"; do
    case $arg in
        --cuda) cuda=true ;;
        -h | --help)
            sed -n '2,5p' "$0" | sed 's/^# \{0,1\}//'
            exit 0
            ;;
        *)
            echo "error: unknown option $arg (the one option is --cuda)" >&2
            exit 2
            ;;
    esac
done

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

# The CUDA libraries (--cuda): every nvidia-* wheel the torch wheel pins, resolved from its
# metadata by pip's dry run (no wheel is fetched for it), then downloaded and their shared
# libraries put beside libtorch's. libtorch_cuda.so then loads, which armprior does at run
# time when train.device is cuda or auto (learner/src/device.rs).
PLATFORMS=()
for glibc in 17 18 24 25 26 27 28; do PLATFORMS+=(--platform "manylinux_2_${glibc}_x86_64"); done
PLATFORMS+=(--platform manylinux2014_x86_64 --platform manylinux2010_x86_64 --platform manylinux1_x86_64)
cuda_stamp="$libtorch/armprior-cuda-installed"
if $cuda && [[ "$(cat "$cuda_stamp" 2>/dev/null)" != "torch-$TORCH_VERSION" ]]; then
    report=.deps/cuda-report.json
    python3 -m pip install --quiet --dry-run --ignore-installed --only-binary=:all: \
        "${PLATFORMS[@]}" --python-version 3.11 --implementation cp --target .deps/none \
        --report "$report" "torch==$TORCH_VERSION"
    mapfile -t pins < <(python3 - "$report" <<'PY'
import json, sys
for item in json.load(open(sys.argv[1]))["install"]:
    name = item["metadata"]["name"]
    if name.startswith("nvidia-"):
        print(f"{name}=={item['metadata']['version']}")
PY
)
    if [[ ${#pins[@]} -eq 0 ]]; then
        echo "error: pip's report for torch==$TORCH_VERSION names no nvidia-* wheels" >&2
        exit 1
    fi
    wheels=.deps/cuda-wheels
    mkdir -p "$wheels"
    python3 -m pip download --quiet --no-deps --only-binary=:all: "${PLATFORMS[@]}" \
        --python-version 3.11 --implementation cp -d "$wheels" "${pins[@]}"
    python3 - "$wheels" "$libtorch/lib" <<'PY'
import pathlib, shutil, sys, zipfile
wheels, lib = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2])
for wheel in wheels.glob("*.whl"):
    with zipfile.ZipFile(wheel) as z:
        for name in z.namelist():
            if name.startswith("nvidia/") and ".so" in pathlib.Path(name).name:
                with z.open(name) as src, open(lib / pathlib.Path(name).name, "wb") as dst:
                    shutil.copyfileobj(src, dst)
PY
    rm -rf "$wheels" "$report" .deps/none
    echo "torch-$TORCH_VERSION" >"$cuda_stamp"
    echo "CUDA libraries installed into $libtorch/lib (${#pins[@]} wheels)."
fi

# The Python tests' venv: eclipse-zenoh, the release that speaks zenoh 1.10's protocol,
# tensorboard, whose event reader checks the runs' tb/ files, and what the Python package
# (python/) is built and tested with: maturin, gymnasium, pytest.
PYTHON_TEST_PACKAGES="eclipse-zenoh==1.10.2 tensorboard==2.21.0 maturin==1.16.0 gymnasium==1.4.0 pytest==9.2.0"
venv=.deps/venv
if [[ "$(cat "$venv/armprior-installed" 2>/dev/null)" != "$PYTHON_TEST_PACKAGES" ]]; then
    python3 -m venv --clear "$venv"
    # shellcheck disable=SC2086 # one word per package
    "$venv/bin/python" -m pip install --quiet $PYTHON_TEST_PACKAGES
    echo "$PYTHON_TEST_PACKAGES" >"$venv/armprior-installed"
fi

# Slurm and munge for tests/slurm.rs, which starts a one-node cluster of its own (munged,
# slurmctld, slurmd) from a temporary folder, on ports of its own. Installed with apt-get as
# root when missing. Debian's packages would start their own munge, slurmctld and slurmd on
# the default socket and ports (6817, 6818) where PID 1 is systemd: a policy-rc.d that says
# no keeps them from starting during the install, and they are disabled after it, so nothing
# but a test's own cluster ever runs.
if ! command -v slurmctld >/dev/null 2>&1 || ! command -v munged >/dev/null 2>&1; then
    if [[ $(id -u) -ne 0 ]]; then
        echo "warning: Slurm and munge are not installed and this is not root: tests/slurm.rs" \
            "will fail; run this script as root, or apt-get install slurm-wlm munge" >&2
    else
        policy=/usr/sbin/policy-rc.d
        own_policy=false
        if [[ ! -e $policy ]]; then
            printf '#!/bin/sh\nexit 101\n' >"$policy"
            chmod +x "$policy"
            own_policy=true
        fi
        install_slurm() {
            DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
                slurm-wlm munge >/dev/null
        }
        install_slurm || { apt-get update -q >/dev/null && install_slurm; } ||
            echo "warning: apt-get could not install slurm-wlm and munge: tests/slurm.rs" \
                "will fail; everything else is set up" >&2
        if $own_policy; then rm -f "$policy"; fi
        if [[ -d /run/systemd/system ]]; then
            for service in slurmctld slurmd munge; do
                systemctl disable --now "$service" >/dev/null 2>&1 || true
            done
        fi
    fi
fi

# Download every crate the workspace pins in Cargo.lock, so the build itself is offline.
cargo fetch --locked

# The Python package (python/, `import armprior`), built by maturin into an abi3 wheel and
# installed into the test venv on every run: cargo rebuilds only what changed, so the venv
# always holds this tree's build, which tests/python.rs checks by its source fingerprint.
wheels=.deps/python-wheel
rm -rf "$wheels"
"$venv/bin/maturin" build --release --quiet --locked --manifest-path python/Cargo.toml \
    --interpreter "$venv/bin/python" --out "$wheels"
"$venv/bin/python" -m pip install --quiet --force-reinstall --no-deps "$wheels"/armprior-*.whl
echo "armprior set-up done."
