use std::path::PathBuf;

/// Why a scene could not be loaded: the file it concerns and a one-paragraph
/// explanation a user can act on.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct SceneError {
    pub path: PathBuf,
    pub message: String,
}

impl SceneError {
    pub fn new(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Self { path: path.into(), message: message.into() }
    }
}
