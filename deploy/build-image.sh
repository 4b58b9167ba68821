#!/usr/bin/env bash
# Builds the `armprior` container image from this checkout alone: no base image is pulled
# (no registry is reachable here), so the image is `FROM scratch` with the armprior binary,
# the shared libraries it loads (libtorch from .deps, glibc from this machine) and the
# dynamic loader, found by ldd. Run scripts/setup.sh first.
#
#   deploy/build-image.sh [--profile release|dev] [--tag armprior:latest] [--binary PATH]
#
# --binary packs an armprior binary already built (the tests pass the one cargo test built)
# instead of building one.
set -euo pipefail
cd "$(dirname "$0")/.."
profile=release
tag=armprior:latest
binary=
while [[ $# -gt 0 ]]; do
    case $1 in
        --profile) profile=$2; shift 2 ;;
        --tag) tag=$2; shift 2 ;;
        --binary) binary=$2; shift 2 ;;
        *) echo "usage: $0 [--profile release|dev] [--tag NAME:TAG] [--binary PATH]" >&2; exit 2 ;;
    esac
done
if [[ -z $binary ]]; then
    cargo build --locked --profile "$profile" --bin armprior
    dir=$([[ $profile == dev ]] && echo debug || echo "$profile")
    binary=target/$dir/armprior
fi

# One staging folder per tag, so two builds at once do not share one.
stage=target/image-rootfs-${tag//[^a-zA-Z0-9]/-}
rm -rf "$stage"
mkdir -p "$stage/tmp" "$stage/runs" "$stage/etc"
cp "$binary" "$stage/armprior"
strip --strip-debug "$stage/armprior"
# Every library the binary loads, at the path the loader will look for it.
ldd "$binary" | awk '$2 == "=>" && $3 ~ /^\// { print $3 } $1 ~ /^\// { print $1 }' | sort -u | while read -r lib; do
    mkdir -p "$stage$(dirname "$lib")"
    cp -L "$lib" "$stage$lib"
done
# The rpath points into .deps/libtorch; keep it at the same absolute path inside.
echo "armprior" >"$stage/etc/hostname"
cp deploy/Dockerfile "$stage.Dockerfile"
docker build -q -f "$stage.Dockerfile" -t "$tag" "$stage"
echo "built $tag ($(du -sh "$stage" | cut -f1) uncompressed)"
