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

/// CPU time (s) process `pid` (or `"self"`) has used, user + system, from
/// `/proc/<pid>/stat` (in the kernel's USER_HZ = 100 ticks a second); NaN
/// when it cannot be read.
pub fn cpu_seconds(pid: &str) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the command name, which is parenthesised and may hold spaces.
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let num = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(f64::NAN);
    (num(11) + num(12)) / 100.0
}
