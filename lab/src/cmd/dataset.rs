//! `lhgd dataset`: write `dataset.lhgd` + `summary.json` and print the per-hook table.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::ProgressBar;
use lhgd_engine::scene::AssetLibrary;

use super::{fraction, out_file};
use crate::dataset::demos::{DemoParams, Variant};
use crate::dataset::file::{DATASET_FILE, Dataset};
use crate::dataset::samples::CloudOptions;
use crate::dataset::{RackSet, dataset_racks, generate_on};
use crate::table;

/// `lhgd dataset` flags.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long, default_value = "assets")]
    pub assets: PathBuf,
    /// Output folder (default: `data/<variant>`, where `lhgd train` looks).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Demonstrations kept per (mug, hook); the paper uses 5.
    #[arg(long, default_value_t = 5)]
    pub demos: usize,
    /// Dataset 2 (both hanging sides, what the shipped model is trained on) or
    /// Dataset 1 (one side per hook).
    #[arg(long, value_enum, default_value = "ds2")]
    pub variant: Variant,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Training samples (random scenes) per demonstration.
    #[arg(long, default_value_t = 8)]
    pub samples_per_demo: usize,
    /// Points per observed mug cloud.
    #[arg(long, default_value_t = 1024)]
    pub points: usize,
    /// Gaussian sensor noise on the cloud (m).
    #[arg(long, default_value_t = 0.0)]
    pub noise_std: f32,
    /// Every cloud is one depth camera's view (ray cast, self-occluded),
    /// as a user's sensor sees the mug; same as `--single-view-fraction 1`.
    #[arg(long)]
    pub partial_view: bool,
    /// Fraction of clouds that are a single camera view; the rest are the
    /// whole surface (a mix for training).
    #[arg(long, value_parser = fraction, conflicts_with = "partial_view")]
    pub single_view_fraction: Option<f32>,
    /// Fraction of flying-pixel outliers in a single view.
    #[arg(long, default_value_t = 0.0, value_parser = fraction)]
    pub outliers: f32,
    /// The paper's five racks (every training mug on every hook) or the
    /// training racks of the broad rack family (for a rack-general model).
    #[arg(long, value_enum, default_value = "paper")]
    pub racks: RackSet,
    /// With `--racks family`: training mugs drawn per hook.
    #[arg(long, default_value_t = 8)]
    pub mugs_per_hook: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl Args {
    /// The output folder: `--out`, else `data/<variant>`.
    pub fn out(&self) -> PathBuf {
        self.out
            .clone()
            .unwrap_or_else(|| PathBuf::from("data").join(self.variant.folder_name()))
    }

    pub fn params(&self) -> DemoParams {
        DemoParams::new(self.demos, self.variant, self.seed)
    }

    pub fn cloud(&self) -> CloudOptions {
        CloudOptions {
            points: self.points,
            noise_std: self.noise_std,
            single_view: self
                .single_view_fraction
                .unwrap_or(if self.partial_view { 1.0 } else { 0.0 }),
            outliers: self.outliers,
        }
    }
}

/// Per-hook aggregation of the pair reports (over all mugs).
pub fn hook_table(d: &Dataset) -> String {
    let mut rows = vec![
        [
            "rack",
            "hook",
            "kept",
            "tried",
            "kept %",
            "fell",
            "not at rest",
            "unthreaded",
            "overlap",
            "flipped",
            "mean settle s",
        ]
        .map(String::from)
        .to_vec(),
    ];
    let mut keys: Vec<(String, String)> = Vec::new();
    for r in &d.reports {
        let k = (r.rack.clone(), r.label.clone());
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    for (rack, label) in keys {
        let rs: Vec<_> = d
            .reports
            .iter()
            .filter(|r| r.rack == rack && r.label == label)
            .collect();
        let kept: usize = rs.iter().map(|r| r.kept).sum();
        let tried: usize = rs.iter().map(|r| r.tried).sum();
        let time: f32 =
            rs.iter().map(|r| r.mean_settle_time * r.kept as f32).sum::<f32>() / kept.max(1) as f32;
        rows.push(vec![
            rack,
            label,
            kept.to_string(),
            tried.to_string(),
            format!("{:.0}", 100.0 * kept as f32 / tried.max(1) as f32),
            rs.iter().map(|r| r.fell).sum::<usize>().to_string(),
            rs.iter().map(|r| r.not_at_rest).sum::<usize>().to_string(),
            rs.iter().map(|r| r.unthreaded).sum::<usize>().to_string(),
            rs.iter().map(|r| r.overlapping).sum::<usize>().to_string(),
            rs.iter().map(|r| r.side_flipped).sum::<usize>().to_string(),
            format!("{time:.2}"),
        ]);
    }
    table::format(&rows)
}

pub fn run(opts: &Args) -> Result<String> {
    if let Some(n) = opts.threads {
        // Fails only when the global pool exists already, which cannot happen
        // before the first parallel job of this process.
        let _ = rayon::ThreadPoolBuilder::new().num_threads(n).build_global();
    }
    let out = opts.out();
    let file = out_file(&out, "dataset", DATASET_FILE)?;
    let lib = AssetLibrary::load(&opts.assets).context("loading assets")?;
    let progress = if opts.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(0)
    };
    let start = Instant::now();
    let racks = dataset_racks(&lib, opts.racks).context("loading the dataset's racks")?;
    if racks.is_empty() {
        anyhow::bail!(
            "{}: no training racks of the rack family; make them with `lhgd assets --train-racks N`",
            opts.assets.display()
        );
    }
    let d = generate_on(
        &lib,
        &racks,
        opts.racks,
        opts.mugs_per_hook,
        &opts.params(),
        opts.samples_per_demo,
        &opts.cloud(),
        &progress,
    );
    let secs = start.elapsed().as_secs_f64();
    d.write(&file)?;
    let summary = serde_json::json!({
        "racks": d.racks,
        "variant": d.variant,
        "seed": d.seed,
        "demos_per_pair": d.demos_per_pair,
        "samples_per_demo": d.samples_per_demo,
        "cloud": d.cloud,
        "demos": d.demos.len(),
        "samples": d.samples.len(),
        "seconds": secs,
        "threads": rayon::current_num_threads(),
        "pairs": d.reports,
    });
    let summary_path = out.join("summary.json");
    std::fs::write(&summary_path, serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("writing {}", summary_path.display()))?;
    let tried: usize = d.reports.iter().map(|r| r.tried).sum();
    Ok(format!(
        "{}\n{} demos kept of {tried} tried, {} samples, {:.1} s on {} threads\nwrote {} and {}\n",
        hook_table(&d),
        d.demos.len(),
        d.samples.len(),
        secs,
        rayon::current_num_threads(),
        file.display(),
        summary_path.display()
    ))
}
