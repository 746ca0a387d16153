//! `cargo xtask export [SCENE...]`: writes each reference scene as binary
//! glTF, `scenes/<name>/scene.glb`, so that other tools can open it. The
//! files are generated rather than kept in the repository (they hold every
//! triangle of the procedural shapes).

use crate::common;
use anyhow::{anyhow, Result};

pub fn run(args: &[String]) -> Result<()> {
    common::reject_options(args)?;
    for scene in common::suite_scenes(args)? {
        let loaded = scene.load()?;
        let path = scene.dir.join("scene.glb");
        caustic_scene::write_glb(&loaded, &path).map_err(|e| anyhow!(e))?;
        let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        eprintln!(
            "{}: wrote {} ({} triangles, {:.1} MB)",
            scene.name,
            path.display(),
            loaded.triangles.positions.len(),
            size as f64 / 1e6
        );
    }
    Ok(())
}
