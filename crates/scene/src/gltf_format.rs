use crate::{LoadOptions, Scene, SceneError};
use std::path::Path;

pub fn load(path: &Path, _options: &LoadOptions) -> Result<Scene, SceneError> {
    Err(SceneError::new(path, "glTF loading is not available yet"))
}
