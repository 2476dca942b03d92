//! `lhgd train`: the flags of [`crate::train::train`] and its summary line.

use std::path::PathBuf;

use anyhow::Result;
use lhgd_engine::model::{DenoiserConfig, ModelKind};

use super::{dataset_file, refuse_file_spelling};
use crate::train::{TrainOptions, train};

/// Which network `lhgd train` fits.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ModelArg {
    Diffusion,
    Regression,
}

/// `lhgd train` flags.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Datasets: folders written by `lhgd dataset --out` (or their
    /// `dataset.lhgd` files); several are concatenated.
    #[arg(long, default_value = "data/ds2", num_args = 1..)]
    pub data: Vec<PathBuf>,
    #[arg(long, default_value = "assets")]
    pub assets: PathBuf,
    /// The instruction-embedding table to condition on; it is copied into the
    /// model's folder (made by `tools/embed_instructions.py`).
    #[arg(long, default_value = "assets/weights/lhgd/language.json")]
    pub language: PathBuf,
    /// The model's folder (default: `assets/weights/lhgd`, or
    /// `assets/weights/regression` for `--model regression`: where `lhgd demo`,
    /// `lhgd eval` and the daemon's default config look).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "diffusion")]
    pub model: ModelArg,
    #[arg(long, default_value_t = 30)]
    pub epochs: usize,
    /// Clouds per batch.
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// (timestep, noise) draws per cloud and batch.
    #[arg(long, default_value_t = 8)]
    pub draws: usize,
    #[arg(long, default_value_t = 1e-3)]
    pub lr: f64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Fraction of samples relabelled "arbitrary" each epoch.
    #[arg(long, default_value_t = 0.25)]
    pub arbitrary_fraction: f64,
    /// Diffusion steps T.
    #[arg(long, default_value_t = 50)]
    pub steps: usize,
    #[arg(long, default_value_t = 5)]
    pub checkpoint_every: usize,
    /// Continue from `<out>/checkpoint`.
    #[arg(long)]
    pub resume: bool,
    #[arg(long)]
    pub quiet: bool,
}

impl Args {
    /// The model folder: `--out`, else the shipped folder of this model kind.
    pub fn out(&self) -> PathBuf {
        self.out.clone().unwrap_or_else(|| {
            self.assets.join("weights").join(match self.model {
                ModelArg::Diffusion => "lhgd",
                ModelArg::Regression => "regression",
            })
        })
    }

    /// The library's training options these flags ask for.
    pub fn options(&self) -> Result<TrainOptions> {
        let out = self.out();
        refuse_file_spelling(&out, "train", "config.json and model.bpk")?;
        Ok(TrainOptions {
            data: self.data.iter().map(|d| dataset_file(d)).collect(),
            assets: self.assets.clone(),
            language: self.language.clone(),
            out,
            kind: match self.model {
                ModelArg::Diffusion => ModelKind::Diffusion,
                ModelArg::Regression => ModelKind::Regression,
            },
            epochs: self.epochs,
            batch: self.batch,
            draws: self.draws,
            lr: self.lr,
            seed: self.seed,
            arbitrary_fraction: self.arbitrary_fraction,
            train_steps: self.steps,
            checkpoint_every: self.checkpoint_every.max(1),
            resume: self.resume,
            net: DenoiserConfig::new(),
            quiet: self.quiet,
        })
    }
}

/// Train and summarise the last epoch.
pub fn run(a: &Args) -> Result<String> {
    let opts = a.options()?;
    let t = train(&opts)?;
    let l = t.logs.last();
    Ok(format!(
        "trained {} epochs: train loss {:.4}, validation loss {:.4}, {:.0} s\n\
         kept epoch {} (lowest validation loss, {:.4})\n\
         wrote {}/{{config.json, model.bpk, loss.csv, loss.png}}\n",
        t.logs.len(),
        l.map_or(f64::NAN, |l| l.train),
        l.map_or(f64::NAN, |l| l.val),
        l.map_or(0.0, |l| l.seconds),
        t.kept.epoch,
        t.kept.val,
        opts.out.display()
    ))
}
