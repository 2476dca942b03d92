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

/// The rows of the first Markdown table after `heading` in docs/WIRE.md,
/// split into trimmed cells (header and separator rows dropped).
pub fn wire_md_table(heading: &str) -> Vec<Vec<String>> {
    let doc = std::fs::read_to_string(repo_root().join("docs/WIRE.md")).expect("docs/WIRE.md");
    let at = doc
        .find(heading)
        .unwrap_or_else(|| panic!("WIRE.md has no `{heading}`"));
    doc[at..]
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .skip(2)
        .map(|l| {
            l.trim_matches('|')
                .split('|')
                .map(|c| c.trim().to_string())
                .collect()
        })
        .collect()
}
