#!/usr/bin/env bash
# Makes a relocatable armprior bundle for a cluster's shared filesystem: OUT/bin/armprior and
# OUT/lib/ with every library of this checkout's libtorch (.deps/libtorch/lib) the binary
# loads. The binary finds them through its rpath's first entry, $ORIGIN/../lib (build/rpath.rs),
# so the bundle works from any path on any node that has the glibc and libstdc++ it names
# (OUT/FLOORS, from the versioned symbols the binary and the libraries need). Run
# scripts/setup.sh first.
#
#   deploy/bundle.sh OUT [--binary PATH]
#
# --binary bundles an armprior binary already built (the tests pass the one cargo test built)
# instead of building the release one.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=
binary=
while [[ $# -gt 0 ]]; do
    case $1 in
        --binary) binary=$2; shift 2 ;;
        -h | --help) sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        -*) echo "usage: $0 OUT [--binary PATH]" >&2; exit 2 ;;
        *) out=$1; shift ;;
    esac
done
if [[ -z $out ]]; then
    echo "usage: $0 OUT [--binary PATH]" >&2
    exit 2
fi
if [[ -e $out && -n "$(ls -A "$out" 2>/dev/null)" ]]; then
    echo "error: $out is not empty; give a new or empty folder" >&2
    exit 1
fi
if [[ -z $binary ]]; then
    (cd "$root" && cargo build --locked --release --bin armprior)
    binary=$root/target/release/armprior
fi
libtorch=$(cd "$root/.deps/libtorch/lib" && pwd)
mkdir -p "$out/bin" "$out/lib"
cp "$binary" "$out/bin/armprior"
# Without its debug information (about two thirds of a release build here).
strip --strip-debug "$out/bin/armprior"
# Each library the loader resolves into .deps/libtorch, under the name the binary or a
# library asks for (ldd's first column), so the loader finds it by that name in OUT/lib.
ldd "$binary" | awk '$2 == "=>" && $3 ~ /^\// { print $1, $3 }' | while read -r name path; do
    case $path in
        "$libtorch"/*) cp -L "$path" "$out/lib/$name" ;;
    esac
done
# The check: the bundle's binary, moved, resolves libtorch from its own lib/ and nothing is
# missing.
resolved=$(ldd "$out/bin/armprior")
if grep -q "not found" <<<"$resolved"; then
    echo "error: the bundle misses libraries:" >&2
    grep "not found" <<<"$resolved" >&2
    exit 1
fi
lib=$(cd "$out/lib" && pwd -P)
# ldd prints $ORIGIN/../lib unresolved (OUT/bin/../lib): compare real paths.
torch=$(awk '$1 ~ /^libtorch_cpu/ { print $3 }' <<<"$resolved")
if [[ -z $torch || "$(realpath "$(dirname "$torch")")" != "$lib" ]]; then
    echo "error: $binary does not look in \$ORIGIN/../lib first (built before build/rpath.rs" \
        "put it there?); rebuild it" >&2
    exit 1
fi
# The floors: the newest glibc and libstdc++ symbol versions anything in the bundle needs.
floor() {
    objdump -T "$out/bin/armprior" "$out"/lib/* 2>/dev/null | grep -o "$1_[0-9][0-9.]*" |
        sort -uV | tail -n 1
}
{
    echo "glibc >= $(floor GLIBC | sed 's/GLIBC_//')"
    echo "libstdc++ >= $(floor GLIBCXX | sed 's/GLIBCXX_//') (GLIBCXX)"
} >"$out/FLOORS"
echo "bundled $binary into $out ($(du -sh "$out" | cut -f1)); it needs:"
sed 's/^/  /' "$out/FLOORS"
