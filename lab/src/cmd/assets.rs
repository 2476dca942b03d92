//! `lhgd assets`: generate the procedural mugs and racks and write them.

use std::path::PathBuf;

use anyhow::{Context, Result};
use lhgd_engine::scene::AssetLibrary;
use lhgd_engine::scene::library::{
    DEFAULT_OUT_OF_FAMILY_MUGS, DEFAULT_OUT_OF_FAMILY_RACKS, DEFAULT_SEED, DEFAULT_TRAIN_MUGS,
    DEFAULT_TRAIN_RACKS, DEFAULT_UNSEEN_MUGS, DEFAULT_UNSEEN_RACKS,
};
use lhgd_engine::scene::rack_family::RackSplit;

use crate::table;

/// `lhgd assets` flags.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Output folder.
    #[arg(long, default_value = "assets")]
    pub out: PathBuf,
    #[arg(long, default_value_t = DEFAULT_SEED)]
    pub seed: u64,
    /// Training mugs, drawn from the broad procedural family.
    #[arg(long, default_value_t = DEFAULT_TRAIN_MUGS)]
    pub train_mugs: usize,
    /// Unseen instances of the same family (held out: never trained on).
    #[arg(long, default_value_t = DEFAULT_UNSEEN_MUGS)]
    pub unseen_mugs: usize,
    /// Out-of-family mugs from regions outside the family (held out, reported apart).
    #[arg(long, default_value_t = DEFAULT_OUT_OF_FAMILY_MUGS)]
    pub out_of_family_mugs: usize,
    /// Training racks of the broad rack family (what a rack-general model trains on).
    #[arg(long, default_value_t = DEFAULT_TRAIN_RACKS)]
    pub train_racks: usize,
    /// Unseen racks of the same family (held out: never trained on).
    #[arg(long, default_value_t = DEFAULT_UNSEEN_RACKS)]
    pub unseen_racks: usize,
    /// Out-of-family racks (held out, reported apart).
    #[arg(long, default_value_t = DEFAULT_OUT_OF_FAMILY_RACKS)]
    pub out_of_family_racks: usize,
}

/// Generate the training, unseen and out-of-family mugs and the five racks
/// from the seed, write them under `--out`, and return the summary table.
pub fn run(a: &Args) -> Result<String> {
    let (out, seed) = (&a.out, a.seed);
    let lib = AssetLibrary::generate(seed, a.train_mugs, a.unseen_mugs, a.out_of_family_mugs)
        .and_then(|lib| lib.with_family(a.train_racks, a.unseen_racks, a.out_of_family_racks))
        .context("generating assets")?;
    let files = lib
        .write(out)
        .with_context(|| format!("writing assets to {}", out.display()))?;
    Ok(format!(
        "{}\n{}\n{}\nwrote {} files to {} (seed {seed})\n",
        mug_table(&lib),
        rack_table(&lib.racks),
        family_table(&lib),
        files.len(),
        out.display()
    ))
}

/// One row per mug: split, shape, dimensions, mesh and solid statistics.
pub fn mug_table(lib: &AssetLibrary) -> String {
    let mut rows = vec![
        [
            "mug",
            "split",
            "handle",
            "r mm",
            "h mm",
            "wall mm",
            "taper",
            "reach mm",
            "opening mm",
            "mass g",
            "tris",
            "parts",
            "volume ml",
            "watertight",
        ]
        .map(String::from)
        .to_vec(),
    ];
    for m in &lib.mugs {
        let Some(p) = &m.meta.params else { continue };
        rows.push(vec![
            m.meta.id.clone(),
            m.meta.split.name().into(),
            p.handle_shape.name().into(),
            format!("{:.1}", p.radius * 1e3),
            format!("{:.1}", p.height * 1e3),
            format!("{:.1}", p.wall * 1e3),
            format!("{:.2}", p.taper),
            format!("{:.1}", p.handle_reach * 1e3),
            m.meta
                .handle_opening
                .map_or("-".into(), |o| format!("{:.1}", 2e3 * o.clearance)),
            format!("{:.0}", m.meta.mass * 1e3),
            m.mesh.triangles.len().to_string(),
            m.solid.parts.len().to_string(),
            format!("{:.1}", m.voxels.volume() * 1e6),
            if m.mesh.closure().is_watertight() {
                "yes"
            } else {
                "NO"
            }
            .into(),
        ]);
    }
    table::format(&rows)
}

/// One row per family rack: split, mount, hook count, ranges of its hooks.
pub fn family_table(lib: &AssetLibrary) -> String {
    use lhgd_engine::scene::rack::Mount;
    let mut rows = vec![
        [
            "split",
            "racks",
            "plate",
            "disc",
            "wall",
            "hooks",
            "length mm",
            "height mm",
            "tilt°",
            "J tips",
            "curved",
            "rect",
        ]
        .map(String::from)
        .to_vec(),
    ];
    for split in [RackSplit::Train, RackSplit::Unseen, RackSplit::OutOfFamily] {
        let racks: Vec<_> = lib
            .generated_family
            .iter()
            .filter(|r| r.meta.split == split)
            .collect();
        let hooks: Vec<_> = racks
            .iter()
            .filter_map(|r| r.meta.params.as_ref())
            .flat_map(|p| &p.hooks)
            .collect();
        if hooks.is_empty() {
            continue;
        }
        let span = |f: &dyn Fn(&lhgd_engine::scene::rack::HookParams) -> f32, scale: f32| {
            let (lo, hi) = hooks
                .iter()
                .map(|h| f(h))
                .fold((f32::MAX, f32::MIN), |(a, b), v| (a.min(v), b.max(v)));
            format!("{:.0}-{:.0}", lo * scale, hi * scale)
        };
        let mounts = |m: Mount| {
            racks
                .iter()
                .filter(|r| r.meta.params.as_ref().is_some_and(|p| p.mount == m))
                .count()
                .to_string()
        };
        rows.push(vec![
            split.name().into(),
            racks.len().to_string(),
            mounts(Mount::Plate),
            mounts(Mount::Disc),
            mounts(Mount::Wall),
            hooks.len().to_string(),
            span(&|h| h.length, 1e3),
            span(&|h| h.height, 1e3),
            span(&|h| h.tilt_deg, 1.0),
            hooks.iter().filter(|h| h.tip_deg > 0.0).count().to_string(),
            hooks.iter().filter(|h| h.bend_deg > 0.0).count().to_string(),
            hooks
                .iter()
                .filter(|h| matches!(h.section, lhgd_engine::scene::rack::Section::Rect { .. }))
                .count()
                .to_string(),
        ]);
    }
    table::format(&rows)
}

/// One row per hook of every rack.
pub fn rack_table(racks: &[lhgd_engine::scene::Rack]) -> String {
    let mut rows = vec![
        [
            "rack",
            "hook",
            "height mm",
            "length mm",
            "tilt°",
            "bend°",
            "section",
            "tris",
            "parts",
        ]
        .map(String::from)
        .to_vec(),
    ];
    for r in racks {
        for h in r.meta.params.iter().flat_map(|p| &p.hooks) {
            rows.push(vec![
                r.meta.id.clone(),
                h.label.clone(),
                format!("{:.0}", h.height * 1e3),
                format!("{:.0}", h.length * 1e3),
                format!("{:.0}", h.tilt_deg),
                format!("{:.0}", h.bend_deg),
                h.section.to_string(),
                r.mesh.triangles.len().to_string(),
                r.solid.parts.len().to_string(),
            ]);
        }
    }
    table::format(&rows)
}
