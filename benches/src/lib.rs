//! Shared fixtures of the benchmarks (criterion benches in `benches/`).

pub mod queries;
pub mod uds;

use std::path::PathBuf;

use lhgd_engine::scene::AssetLibrary;

/// The committed assets, loaded (benchmarks measure the shipped geometry).
pub fn assets() -> AssetLibrary {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets");
    AssetLibrary::load(&root).expect("committed assets load; run `lhgd assets --out assets`")
}
