//! With the `embree` feature, tells the linker where Embree 4 is: in
//! `$EMBREE_DIR/lib`, as `scripts/install-embree.sh` lays it out. A build
//! without the feature needs nothing and does nothing here.

use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var_os("CARGO_FEATURE_EMBREE").is_none() {
        return;
    }
    println!("cargo:rerun-if-env-changed=EMBREE_DIR");
    let hint = "install Embree with `scripts/install-embree.sh [PREFIX]` and `export EMBREE_DIR=PREFIX` \
                (default PREFIX: $HOME/.local/embree4), or build without `--features embree`";
    let Some(dir) = std::env::var_os("EMBREE_DIR").map(PathBuf::from) else {
        panic!("the `embree` feature needs EMBREE_DIR, the directory holding lib/libembree4.so: {hint}");
    };
    let lib = dir.join("lib");
    if !lib.join("libembree4.so").exists() {
        panic!("EMBREE_DIR={} has no lib/libembree4.so: {hint}", dir.display());
    }
    println!("cargo:rerun-if-changed={}", lib.join("libembree4.so").display());
    // No rpath: `rustc-link-arg` would reach only this package's own tests,
    // not the binaries and tests of the crates above it. The install script
    // instead sets the library's soname to its absolute path, which every
    // program linked against it records and the loader opens directly.
    println!("cargo:rustc-link-search=native={}", lib.display());
}
