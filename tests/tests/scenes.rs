//! Every scene shipped in `scenes/` loads without error or warning.

use caustic_scene::LoadOptions;
use std::path::Path;

fn toml_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            toml_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "toml") {
            out.push(path);
        }
    }
}

#[test]
fn every_shipped_scene_loads_cleanly() {
    let mut files = Vec::new();
    toml_files(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes"), &mut files);
    assert!(files.len() >= 7, "found only {files:?}");
    for f in &files {
        let scene = caustic_scene::load(f, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        assert!(scene.warnings.is_empty(), "{}: {:?}", f.display(), scene.warnings);
    }
}
