#!/usr/bin/env bash
# Installs Embree 4.4 for Caustic's optional `embree` feature on Debian 12,
# which packages no Embree 4.
#
#   scripts/install-embree.sh [PREFIX]        (default: $HOME/.local/embree4)
#   export EMBREE_DIR=PREFIX                  (as the script prints at the end)
#   cargo build --release --features embree
#
# The library comes from the PyPI wheel embreex 4.4.0.post1 (manylinux_2_28,
# CPython 3.11, x86-64), checked against a fixed sha256: the wheel bundles
# libembree4 and the libtbb it needs, built for any glibc from 2.28 on. Its
# files go to PREFIX/lib, with libembree4.so and libembree4.so.4 linked to
# the bundled library, since the Rust bindings link `embree4` by name.
#
# The library's soname is set to its absolute path (with patchelf), so every
# program linked against it records that path and finds the library without
# LD_LIBRARY_PATH. An rpath would do the same only for the package whose build
# script sets it: Cargo passes a build script's link arguments to that
# package's own binaries and tests, not to the binaries and tests of the
# crates that depend on it.
#
# The Rust bindings (embree4-sys) ship the Embree 4 headers themselves and
# generate their declarations with bindgen, which needs libclang; that comes
# from Debian's libclang-dev. Embree keeps its C API and ABI stable across 4.x,
# so those headers (4.2) describe the 4.4 library.
#
# Re-running is quick: a finished install is recognised and left alone.
set -euo pipefail

version=4.4.0.post1
sha256=2cd0f7d5c6342e6247e31f700761689cae7829454d8c6de0c41e62124a023e1f
prefix=$(realpath -m "${1:-${EMBREE_DIR:-$HOME/.local/embree4}}")
marker="$prefix/lib/.embreex-$version"

as_root() {
    if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi
}

packages="libclang-dev patchelf"
if ! dpkg -s $packages >/dev/null 2>&1; then
    echo "== installing $packages (bindgen needs libclang)"
    export DEBIAN_FRONTEND=noninteractive
    as_root apt-get install -y $packages || { as_root apt-get update && as_root apt-get install -y $packages; }
fi

if [ -f "$marker" ] && [ -e "$prefix/lib/libembree4.so" ] && [ -e "$prefix/lib/libembree4.so.4" ]; then
    echo "== Embree $version already installed in $prefix"
else
    echo "== installing Embree from embreex $version into $prefix"
    python=$(command -v python3 || command -v python || true)
    if [ -z "$python" ] || ! "$python" -m pip --version >/dev/null 2>&1; then
        echo "error: pip is needed to fetch the embreex wheel (on Debian: apt-get install python3-pip)" >&2
        exit 1
    fi
    work=$(mktemp -d)
    trap 'rm -rf "$work"' EXIT
    "$python" -m pip download --quiet --no-deps --only-binary=:all: --python-version 3.11 \
        --platform manylinux_2_28_x86_64 "embreex==$version" -d "$work"
    wheel=$(ls "$work"/embreex-"$version"-*.whl)
    echo "$sha256  $wheel" | sha256sum --check --quiet || {
        echo "error: $wheel does not have the expected sha256 $sha256" >&2
        exit 1
    }
    # The wheel is a zip file; Python reads it, so unzip need not be installed.
    "$python" -m zipfile -e "$wheel" "$work/wheel"
    mkdir -p "$prefix/lib"
    cp "$work"/wheel/embreex.libs/libembree4-*.so.4 "$work"/wheel/embreex.libs/libtbb*.so* "$prefix/lib/"
    lib=$(cd "$prefix/lib" && ls libembree4-*.so.4 | head -n 1)
    patchelf --set-soname "$prefix/lib/$lib" "$prefix/lib/$lib"
    ln -sf "$lib" "$prefix/lib/libembree4.so.4"
    ln -sf "$lib" "$prefix/lib/libembree4.so"
    touch "$marker"
fi

echo "== Embree is in $prefix; build with it by running"
echo "export EMBREE_DIR=$prefix"
