//! lhgd-engine: everything goal-pose inference needs, and no I/O policy.
//!
//! - [`geometry`]: the one math alias module (f32, glam via parry) and SO(3)/SE(3) maps.
//! - [`scene`]: procedural mugs and racks, their files, solids, voxels, the success test.

pub mod completion;
pub mod estimate;
pub mod gdc;
pub mod geometry;
pub mod igso3;
pub mod language;
pub mod model;
pub mod pipeline;
pub mod scene;
pub mod schedule;

/// ARCHITECTURE.md's engine invariants that reading the source can check: no
/// environment, no thread RNG, no logging or CLI setup, and the clock read only
/// where timings and deadlines live. Test modules are not scanned.
#[cfg(test)]
mod invariants {
    use std::path::{Path, PathBuf};

    /// Each source file under `src/`, cut at its first `#[cfg(test)]`.
    fn sources() -> Vec<(PathBuf, String)> {
        let mut out = Vec::new();
        let mut stack = vec![Path::new(env!("CARGO_MANIFEST_DIR")).join("src")];
        while let Some(dir) = stack.pop() {
            for e in std::fs::read_dir(&dir).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.extension().is_some_and(|x| x == "rs") {
                    let text = std::fs::read_to_string(&p).unwrap();
                    let code = text.split("#[cfg(test)]").next().unwrap_or("").to_string();
                    out.push((p, code));
                }
            }
        }
        assert!(out.len() > 20, "found only {} source files", out.len());
        out
    }

    fn uses(code: &str, needle: &str) -> bool {
        code.lines()
            .filter(|l| !l.trim_start().starts_with("//"))
            .any(|l| l.contains(needle))
    }

    #[test]
    fn the_engine_reads_no_environment_and_no_hidden_randomness() {
        // Split so that this file does not match itself.
        let banned = [
            concat!("std::", "env"),
            concat!("thread_", "rng"),
            concat!("rand::", "rng()"),
            concat!("rand::", "random"),
            concat!("tracing_", "subscriber"),
            concat!("clap", "::"),
            concat!("SystemTime", "::"),
        ];
        for (path, code) in sources() {
            for b in banned {
                assert!(!uses(&code, b), "{} uses {b}", path.display());
            }
        }
    }

    #[test]
    fn the_clock_is_read_only_for_timings_and_deadlines() {
        let clock = concat!("Instant::", "now");
        let readers: Vec<String> = sources()
            .into_iter()
            .filter(|(_, code)| uses(code, clock))
            .map(|(p, _)| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        // pipeline: stage timings and deadline checks; gdc: deadline checks
        // between iterations. Neither changes a pose.
        let mut sorted = readers.clone();
        sorted.sort();
        assert_eq!(sorted, ["gdc.rs", "pipeline.rs"], "{readers:?}");
    }
}
