//! The integration tests of this package, as modules of one executable:
//! each file directly under `tests/` would otherwise be linked on its own.

mod checkpoint;
mod cli;

use std::path::PathBuf;

/// A file of the tests of `group` in this test process's own directory. The directory is named by the process id
/// and the time it started, and made empty: an earlier process with the same id (two test runs in one container)
/// may have left its files behind, which a test that an output is not written, or that a checkpoint found at a
/// new render's path is refused, would find.
fn tmp_file(group: &str, name: &str) -> PathBuf {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    let dir = DIR.get_or_init(|| {
        let start = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
        let dir = std::env::temp_dir().join(format!("caustic-cli-tests-{}-{start}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    });
    let dir = dir.join(group);
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}
