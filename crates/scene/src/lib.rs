//! Scenes: geometry with materials, lights and a camera, loaded from the
//! native TOML format, glTF 2.0 or OBJ + MTL into one [`Scene`], plus the
//! report of which effects a scene calls for.
//!
//! This is the only kernel-side crate that does I/O. Loading errors are
//! [`SceneError`]s naming the file and what is wrong with it.

mod builder;
mod camera;
mod coincident;
mod environment;
mod error;
mod features;
mod gltf_check;
mod gltf_format;
mod gltf_write;
mod light;
mod obj_format;
mod scene;
mod texture;
mod toml_format;

pub use builder::{SceneBuilder, DEFAULT_RESOLUTION, DEFAULT_TEXTURE_BUDGET};
pub use camera::{Camera, Projection};
pub use coincident::Coincident;
pub use environment::{Environment, EnvironmentKind, EnvironmentSource};
pub use error::SceneError;
pub use features::SceneFeatures;
pub use gltf_write::{glb_container, to_glb, write_glb, SPHERE_LIGHT_SEGMENTS};
pub use light::{spot_falloff, EmissionMap, EmittedPhoton, EmitterTriangle, Light, LightId, LightSample, LightSet};
pub use scene::{EnvironmentLight, Scene, SphereShape, SurfaceHit, Triangles, NO_LIGHT};
pub use texture::{
    decode_image, load_image_file, AlphaMode, Filter, Image, MaterialTextures, Pbr, TextureRef, TextureSampler,
    Textures, Wrap, NO_TEXTURE,
};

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
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadOptions {
    pub light_units: LightUnits,
    pub accel: AccelBackend,
    /// Bytes of decoded texels the scene may hold (`None`: [`DEFAULT_TEXTURE_BUDGET`]); past it the largest images
    /// are halved until the textures fit, with a warning.
    pub texture_memory: Option<usize>,
    /// An environment light, replacing the one the file sets (`--environment`).
    pub environment: Option<EnvironmentSource>,
}

impl LoadOptions {
    /// The texture budget in bytes.
    pub fn texture_budget(&self) -> usize {
        self.texture_memory.unwrap_or(DEFAULT_TEXTURE_BUDGET)
    }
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
    guarded(name, || toml_format::load_str(text, name, dir, options))
}

/// Loads a scene file, choosing the format by extension: `.toml`, `.gltf`,
/// `.glb` or `.obj`.
pub fn load(path: &Path, options: &LoadOptions) -> Result<Scene, SceneError> {
    guarded(path, || load_unguarded(path, options))
}

fn load_unguarded(path: &Path, options: &LoadOptions) -> Result<Scene, SceneError> {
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

thread_local! {
    static LOADING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// True while this thread runs a loader behind its panic boundary. A
/// program's panic hook can stay quiet then, since the panic becomes a
/// [`SceneError`] that says what happened.
pub fn loading_on_this_thread() -> bool {
    LOADING.with(|l| l.get())
}

/// Runs a loader behind a panic boundary: a panic inside it (in Caustic's
/// own code or in a third-party parser) becomes an error naming the file,
/// so that bad input never ends the process. The loaders build their scene
/// from scratch and share no state with the caller, so nothing half-made
/// outlives the unwind.
fn guarded(path: &Path, f: impl FnOnce() -> Result<Scene, SceneError>) -> Result<Scene, SceneError> {
    struct Flag(bool);
    impl Drop for Flag {
        fn drop(&mut self) {
            LOADING.with(|l| l.set(self.0));
        }
    }
    let _restore = Flag(LOADING.with(|l| l.replace(true)));
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(result) => result,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "no message".to_string());
            Err(SceneError::new(
                path,
                format!(
                    "the loader failed on this file with an internal error ({what}). This is a bug in Caustic or in a \
                     library it uses, not in your file alone: please report it with the file attached"
                ),
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_inside_a_loader_becomes_an_error_naming_the_file() {
        let path = Path::new("broken.gltf");
        let e = guarded(path, || panic!("index out of bounds: the len is 0 but the index is 7")).unwrap_err();
        assert_eq!(e.path, path);
        assert!(e.message.contains("index out of bounds: the len is 0 but the index is 7"), "{}", e.message);
        assert!(e.message.contains("bug"), "{}", e.message);
        assert!(!loading_on_this_thread(), "the flag is cleared after the unwind");
        let e = guarded(path, || std::panic::panic_any(42u32)).unwrap_err();
        assert!(e.message.contains("no message"), "{}", e.message);
    }

    #[test]
    fn the_loading_flag_is_set_only_inside_the_boundary() {
        assert!(!loading_on_this_thread());
        let inside = guarded(Path::new("x.toml"), || {
            assert!(loading_on_this_thread());
            Err(SceneError::new("x.toml", "checked"))
        });
        assert_eq!(inside.unwrap_err().message, "checked");
        assert!(!loading_on_this_thread());
    }
}
