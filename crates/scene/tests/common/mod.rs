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
