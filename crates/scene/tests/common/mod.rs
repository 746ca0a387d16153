//! Helpers shared by the loader tests.

#![allow(dead_code)]

use caustic_scene::{load, LoadOptions, Scene, SceneError};
use std::path::{Path, PathBuf};

/// A fresh, empty directory for one test of one suite.
pub fn temp_dir(suite: &str, test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("caustic-{suite}-tests-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Loads without letting a panic escape: a panic fails the test with a
/// clear message instead of aborting it.
pub fn load_safely_with(path: &Path, options: &LoadOptions) -> Result<Scene, SceneError> {
    match std::panic::catch_unwind(|| load(path, options)) {
        Ok(r) => r,
        Err(_) => panic!("loading {} panicked", path.display()),
    }
}

/// [`load_safely_with`] the default options.
pub fn load_safely(path: &Path) -> Result<Scene, SceneError> {
    load_safely_with(path, &LoadOptions::default())
}

/// Standard base64 with padding, for data URIs.
pub fn base64(data: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for chunk in data.chunks(3) {
        let b = [chunk[0], *chunk.get(1).unwrap_or(&0), *chunk.get(2).unwrap_or(&0)];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for i in 0..4 {
            if i <= chunk.len() {
                out.push(ALPHABET[(n >> (18 - 6 * i) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// A small OBJ with a material library `m.mtl` ([`MTL`]): a lamp quad.
pub const OBJ: &str = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nvt 0 0\nvt 1 0\nvt 1 1\nusemtl lamp\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/1/1\n";
/// The material library of [`OBJ`].
pub const MTL: &str = "newmtl lamp\nKd 0.5 0.5 0.5\nKe 2 2 2\nnewmtl glass\nillum 7\nNi 1.5\nTf 0.9 0.9 0.9\n";
