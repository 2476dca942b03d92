//! `lhgd dataset`: write `dataset.lhgd` + `summary.json` and print the per-hook table.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::ProgressBar;
use lhgd_engine::scene::AssetLibrary;

use crate::dataset::demos::DemoParams;
use crate::dataset::file::Dataset;
use crate::dataset::generate;
use crate::dataset::samples::CloudOptions;
use crate::table;

pub struct Options<'a> {
    pub assets: &'a Path,
    pub out: &'a Path,
    pub params: DemoParams,
    pub samples_per_demo: usize,
    pub cloud: CloudOptions,
    pub quiet: bool,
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

pub fn run(opts: &Options<'_>) -> Result<String> {
    let lib = AssetLibrary::load(opts.assets).context("loading assets")?;
    std::fs::create_dir_all(opts.out).with_context(|| format!("creating {}", opts.out.display()))?;
    let progress = if opts.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(0)
    };
    let start = Instant::now();
    let d = generate(&lib, &opts.params, opts.samples_per_demo, &opts.cloud, &progress);
    let secs = start.elapsed().as_secs_f64();
    let file = opts.out.join("dataset.lhgd");
    d.write(&file)?;
    let summary = serde_json::json!({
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
    let summary_path = opts.out.join("summary.json");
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
