//! Helpers shared by the cross-crate integration tests in `tests/tests/`.

pub mod clients;
pub mod harness;

use std::path::PathBuf;

/// The repository root (this crate lives in `tests/`).
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// The committed procedural assets.
pub fn committed_assets() -> PathBuf {
    repo_root().join("assets")
}
