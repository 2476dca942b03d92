//! One module per `lhgd` subcommand: its flags as a clap `Args` struct and a
//! `run` that takes them. The grammar every command shares:
//!
//! - `--out` is always a **folder** (created when missing); the files a command
//!   writes into it have fixed names (`demo.png`, `plan.png`, `dataset.lhgd`, …).
//! - `--weights` is always **one model's folder** (`config.json` + `model.bpk`);
//!   `lhgd eval`, which compares several models, takes their parent as `--models`.
//! - `--assets` is the folder `lhgd assets` writes.
//! - The defaults chain: `lhgd assets` → `assets/`, `lhgd dataset` →
//!   `data/ds2/`, `lhgd train` reads `data/ds2/` and writes
//!   `assets/weights/lhgd/` — where `lhgd demo`, `lhgd eval` and the daemon's
//!   default config look.
//!
//! Spellings of the older grammar (`--out demo.png`, `lhgd eval --weights`,
//! `--obj FILE`) are refused with a message naming the new one.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use lhgd_engine::model::CONFIG_FILE;

use crate::dataset::file::DATASET_FILE;

pub mod assets;
pub mod dataset;
pub mod demo;
pub mod eval;
pub mod mug;
pub mod plan;
pub mod rack;
pub mod show_scene;
pub mod train;

/// Whether `c` may appear in an asset id (it names files and is sent on the wire).
fn id_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_' || c == '-'
}

/// The id an imported asset gets: `--id`, else the file's stem with anything
/// but letters, digits, `_` and `-` replaced (`fallback` for an empty stem);
/// a given id with other characters is refused.
pub fn import_id(given: Option<&str>, path: &Path, fallback: &str) -> Result<String> {
    let id = match given {
        Some(id) => id.to_string(),
        None => {
            let stem = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let id: String = stem.chars().map(|c| if id_char(c) { c } else { '_' }).collect();
            if id.is_empty() { fallback.into() } else { id }
        }
    };
    if id.is_empty() || !id.chars().all(id_char) {
        bail!("--id {id:?}: use letters, digits, `_` and `-` only (it names files and is sent on the wire)");
    }
    Ok(id)
}

/// Run `f` with the panic hook silenced: parry's mesh decomposition can panic
/// inside `lhgd mug import` (the import catches it and answers an error, after
/// one retry), and the default hook would print that panic, with a backtrace,
/// above the clear message. The hook is the process's; it is restored after.
pub fn without_panic_messages<T>(f: impl FnOnce() -> T) -> T {
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let out = f();
    std::panic::set_hook(hook);
    out
}

/// The flags of a command that loads one model.
#[derive(clap::Args, Debug, Clone)]
pub struct ModelArgs {
    /// Asset folder (written by `lhgd assets`).
    #[arg(long, default_value = "assets")]
    pub assets: PathBuf,
    /// One model's folder (written by `lhgd train --out`).
    #[arg(long, default_value = "assets/weights/lhgd")]
    pub weights: PathBuf,
}

impl ModelArgs {
    /// The model folder, refused with the fix when it is the parent of several
    /// models (what `--weights` meant for `lhgd eval` before `--models`).
    pub fn weights(&self) -> Result<&Path> {
        let w = &self.weights;
        if !w.join(CONFIG_FILE).exists() && w.join("lhgd").join(CONFIG_FILE).exists() {
            bail!(
                "--weights {} holds several models; `--weights` is one model's folder: use --weights {}",
                w.display(),
                w.join("lhgd").display()
            );
        }
        Ok(w)
    }
}

/// Extensions that mark a path as a file, not the folder `--out` names.
const FILE_EXTENSIONS: [&str; 8] = ["png", "obj", "md", "json", "lhgd", "bpk", "csv", "txt"];

/// The path of `file` inside the `--out` folder `out` of `lhgd <command>`,
/// creating the folder (after [`refuse_file_spelling`]).
pub fn out_file(out: &Path, command: &str, file: &str) -> Result<PathBuf> {
    refuse_file_spelling(out, command, file)?;
    std::fs::create_dir_all(out)
        .map_err(|e| anyhow::anyhow!("creating the --out folder {}: {e}", out.display()))?;
    Ok(out.join(file))
}

/// Refuses an `--out` that names a file — an existing one, or one with a
/// file's extension, as `--out demo.png` did before `--out` meant a folder
/// everywhere — with the spelling that works; `file` is what `lhgd <command>`
/// writes into the folder.
pub fn refuse_file_spelling(out: &Path, command: &str, file: &str) -> Result<()> {
    let looks_like_file = out
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| FILE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()));
    if out.is_file() || (looks_like_file && !out.is_dir()) {
        let parent = out
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        bail!(
            "--out {} names a file; `--out` is a folder for every lhgd command (`lhgd {command}` writes {file} into it): use --out {}",
            out.display(),
            parent.display()
        );
    }
    Ok(())
}

/// A dataset given as the folder `lhgd dataset --out` wrote, or as its file.
pub fn dataset_file(path: &Path) -> PathBuf {
    if path.is_dir() {
        path.join(DATASET_FILE)
    } else {
        path.to_path_buf()
    }
}

/// A clap value parser for a fraction in [0, 1].
pub fn fraction(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|e| format!("`{s}` is not a number: {e}"))?;
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} is not a fraction in [0, 1]"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_names_a_folder_and_a_file_spelling_gets_the_fix() {
        let tmp = tempfile::tempdir().unwrap();
        let png = out_file(&tmp.path().join("a/b"), "demo", "demo.png").unwrap();
        assert_eq!(png, tmp.path().join("a/b/demo.png"));
        assert!(tmp.path().join("a/b").is_dir());
        let err = out_file(&tmp.path().join("x/demo.png"), "demo", "demo.png")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("is a folder for every lhgd command")
                && err.contains(&format!("--out {}", tmp.path().join("x").display())),
            "{err}"
        );
        assert!(!tmp.path().join("x").exists(), "a refused --out creates nothing");
    }

    #[test]
    fn the_parent_of_several_models_is_refused_as_weights() {
        let tmp = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(tmp.path().join("lhgd")).unwrap();
        std::fs::write(tmp.path().join("lhgd/config.json"), "{}").unwrap();
        let parent = ModelArgs {
            assets: "assets".into(),
            weights: tmp.path().to_path_buf(),
        };
        let err = parent.weights().unwrap_err().to_string();
        assert!(
            err.contains("one model's folder") && err.contains("/lhgd"),
            "{err}"
        );
        let one = ModelArgs {
            weights: tmp.path().join("lhgd"),
            ..parent
        };
        assert_eq!(one.weights().unwrap(), tmp.path().join("lhgd"));
    }
}
