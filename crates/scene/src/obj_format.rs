use crate::{LoadOptions, Scene, SceneError};
use caustic_geometry::Mesh;
use std::path::Path;

pub fn load(path: &Path, _options: &LoadOptions) -> Result<Scene, SceneError> {
    Err(SceneError::new(path, "OBJ loading is not available yet"))
}

pub fn read_meshes(path: &Path) -> Result<Mesh, SceneError> {
    Err(SceneError::new(path, "OBJ loading is not available yet"))
}
