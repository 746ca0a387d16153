//! Scenes: geometry with materials, lights and a camera, loaded from the
//! native TOML format, glTF 2.0 or OBJ + MTL into one [`Scene`], plus the
//! report of which effects a scene calls for.
//!
//! This is the only kernel-side crate that does I/O. Loading errors are
//! [`SceneError`]s naming the file and what is wrong with it.

mod builder;
mod camera;
mod coincident;
mod error;
mod features;
mod gltf_format;
mod gltf_write;
mod light;
mod obj_format;
mod scene;
mod toml_format;

pub use builder::{SceneBuilder, DEFAULT_RESOLUTION};
pub use camera::Camera;
pub use coincident::Coincident;
pub use error::SceneError;
pub use features::SceneFeatures;
pub use gltf_write::{to_glb, write_glb, SPHERE_LIGHT_SEGMENTS};
pub use light::{spot_falloff, EmittedPhoton, EmitterTriangle, Light, LightId, LightSample, LightSet};
pub use scene::{Scene, SphereShape, SurfaceHit, Triangles, NO_LIGHT};

use caustic_geometry::AccelBackend;
use std::path::Path;

/// How `KHR_lights_punctual` intensities are read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LightUnits {
    /// Photometric, as the glTF specification says: candela for point and
    /// spot lights, lux for directional ones, converted at 683 lm/W.
    #[default]
    Photometric,
    /// The values are already radiometric (W/sr and W/m^2).
    Raw,
}

/// Options that affect how a file becomes a scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LoadOptions {
    pub light_units: LightUnits,
    pub accel: AccelBackend,
}

/// The built-in default scene: a Cornell box with a glass sphere, a mirror
/// sphere and a small ceiling light, in the native format.
pub const DEFAULT_SCENE_TOML: &str = include_str!("default_scene.toml");

/// Loads the built-in default scene.
pub fn load_default(options: &LoadOptions) -> Result<Scene, SceneError> {
    toml_format::load_str(DEFAULT_SCENE_TOML, Path::new("<built-in default scene>"), Path::new("."), options)
}

/// Loads a native-format scene from text. `name` stands for the file in
/// error messages and `dir` resolves relative mesh paths.
pub fn load_toml_str(text: &str, name: &Path, dir: &Path, options: &LoadOptions) -> Result<Scene, SceneError> {
    toml_format::load_str(text, name, dir, options)
}

/// Loads a scene file, choosing the format by extension: `.toml`, `.gltf`,
/// `.glb` or `.obj`.
pub fn load(path: &Path, options: &LoadOptions) -> Result<Scene, SceneError> {
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default();
    if !path.exists() {
        return Err(SceneError::new(path, "no such file"));
    }
    match ext.as_str() {
        "toml" => toml_format::load(path, options),
        "gltf" | "glb" => gltf_format::load(path, options),
        "obj" => obj_format::load(path, options),
        _ => Err(SceneError::new(
            path,
            format!("unknown scene format `.{ext}`: expected a .toml (native), .gltf, .glb or .obj file"),
        )),
    }
}
