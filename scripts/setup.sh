#!/usr/bin/env bash
# Installs what armprior's build and tests need on a fresh machine. Safe to run again.
# Today that is the Rust toolchain's crates; nothing else is needed for the tests.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v cargo >/dev/null 2>&1; then
    echo "error: cargo not found. Install Rust 1.86 or newer (https://rustup.rs), then rerun." >&2
    exit 1
fi
for component in rustfmt clippy; do
    if ! cargo "${component/rustfmt/fmt}" --version >/dev/null 2>&1; then
        rustup component add "$component"
    fi
done
# Download every crate the workspace pins in Cargo.lock, so the build itself is offline.
cargo fetch --locked
echo "armprior set-up done."
