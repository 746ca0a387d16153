//! Shared set-up of the criterion benchmarks.

use caustic_scene::{LoadOptions, Scene};

/// The built-in default scene at the given resolution.
pub fn default_scene(width: u32, height: u32) -> Scene {
    let mut s = caustic_scene::load_default(&LoadOptions::default()).expect("the built-in scene loads");
    s.camera.width = width;
    s.camera.height = height;
    s
}
