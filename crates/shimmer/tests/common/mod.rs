//! Helpers shared by the integration tests of both crates (the CLI's tests include this file
//! by path).

use std::path::{Path, PathBuf};

/// `../shared/data` beside the project, or `None` (with a message saying the tests that need
/// it are skipped) when it is absent.
pub fn data() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipped: {} is absent", p.display());
        None
    }
}
