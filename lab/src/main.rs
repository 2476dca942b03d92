//! `lhgd`: the lab command line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// burn allocates per tensor op; mimalloc is ~3× faster than glibc's malloc for it.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;
use lhgd::cmd;
use lhgd_engine::scene::library::{
    DEFAULT_OUT_OF_FAMILY_MUGS, DEFAULT_SEED, DEFAULT_TRAIN_MUGS, DEFAULT_UNSEEN_MUGS,
};

#[derive(Parser)]
#[command(
    name = "lhgd",
    version,
    about = "LHGD lab: assets, scenes (and later datasets, training, evaluation)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// End to end: plan goal poses for every instruction of every rack, check them
    /// (success test, physics drop test) and render the best.
    Demo {
        #[arg(long, default_value = "assets")]
        assets: PathBuf,
        #[arg(long, default_value = "assets/weights/lhgd")]
        weights: PathBuf,
        #[arg(long, default_value = "mug_unseen_000")]
        mug: String,
        #[arg(long, default_value_t = 32)]
        k: usize,
        /// Reverse-diffusion steps (default: as trained).
        #[arg(long)]
        steps: Option<usize>,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long, default_value = "demo.png")]
        out: PathBuf,
        /// Treat the mug as unknown: collision checks on its completed cloud (body of revolution + mirrored handle).
        #[arg(long)]
        unknown_mug: bool,
    },
    /// The paper's experiments: Tables I-III, Fig. 9 and robustness rows, as
    /// EVAL.md + eval.json + fig9.png in --out.
    Eval {
        #[arg(long, default_value = "assets")]
        assets: PathBuf,
        /// Folder holding `lhgd/`, `lhgd_ds1/` and `regression/` weights.
        #[arg(long, default_value = "assets/weights")]
        weights: PathBuf,
        /// Trials per (mug, rack, instruction) combination.
        #[arg(long, default_value_t = 10)]
        trials: usize,
        #[arg(long, default_value_t = 8)]
        k: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// One rack, one seen and one unseen mug, 1 trial each: minutes, same code.
        #[arg(long)]
        quick: bool,
        /// Comma-separated subset: settings,table1,table2,table3,fig9.
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
        #[arg(long, default_value = "eval")]
        out: PathBuf,
        /// Also write the report to this file (e.g. EVAL.md), keeping its
        /// section headed "## Commentary (kept by `lhgd eval`)".
        #[arg(long)]
        report: Option<PathBuf>,
    },
    /// One query: ranked candidates as a table, the scene as PNG (or OBJ).
    Plan {
        #[arg(long, default_value = "assets")]
        assets: PathBuf,
        #[arg(long, default_value = "assets/weights/lhgd")]
        weights: PathBuf,
        #[arg(long, default_value = "rack_height")]
        rack: String,
        #[arg(long, default_value = "mug_unseen_000")]
        mug: String,
        #[arg(long, default_value = "place the mug on the higher rack")]
        instruction: String,
        #[arg(long, default_value_t = 8)]
        k: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Withhold the mug's pose; the pipeline estimates it from the cloud.
        #[arg(long)]
        estimate_pose: bool,
        /// Collision checks on the completed cloud instead of the mug's mesh.
        #[arg(long)]
        unknown_mug: bool,
        /// `.png` or `.obj`.
        #[arg(long, default_value = "plan.png")]
        out: PathBuf,
    },
    /// Generate the procedural mugs and racks (OBJ + JSON) from a seed.
    Assets {
        /// Output folder.
        #[arg(long, default_value = "assets")]
        out: PathBuf,
        #[arg(long, default_value_t = DEFAULT_SEED)]
        seed: u64,
        /// Training mugs, drawn from the broad procedural family.
        #[arg(long, default_value_t = DEFAULT_TRAIN_MUGS)]
        train_mugs: usize,
        /// Unseen instances of the same family (held out: never trained on).
        #[arg(long, default_value_t = DEFAULT_UNSEEN_MUGS)]
        unseen_mugs: usize,
        /// Out-of-family mugs from regions outside the family (held out, reported apart).
        #[arg(long, default_value_t = DEFAULT_OUT_OF_FAMILY_MUGS)]
        out_of_family_mugs: usize,
    },
    /// Physics-made demonstrations and training samples (Dataset 1 or 2).
    Dataset {
        #[arg(long, default_value = "assets")]
        assets: PathBuf,
        #[arg(long, default_value = "data/ds1")]
        out: PathBuf,
        /// Demonstrations kept per (mug, hook); the paper uses 5.
        #[arg(long, default_value_t = 5)]
        demos: usize,
        #[arg(long, value_enum, default_value = "ds1")]
        variant: lhgd::dataset::demos::Variant,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Training samples (random scenes) per demonstration.
        #[arg(long, default_value_t = 8)]
        samples_per_demo: usize,
        /// Points per observed mug cloud.
        #[arg(long, default_value_t = 1024)]
        points: usize,
        /// Gaussian sensor noise on the cloud (m).
        #[arg(long, default_value_t = 0.0)]
        noise_std: f32,
        /// Every cloud is one depth camera's view (ray cast, self-occluded),
        /// as a user's sensor sees the mug; same as `--single-view-fraction 1`.
        #[arg(long)]
        partial_view: bool,
        /// Fraction of clouds that are a single camera view; the rest are the
        /// whole surface (a mix for training).
        #[arg(long, value_parser = fraction, conflicts_with = "partial_view")]
        single_view_fraction: Option<f32>,
        /// Fraction of flying-pixel outliers in a single view.
        #[arg(long, default_value_t = 0.0, value_parser = fraction)]
        outliers: f32,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Train the denoiser (or the regression baseline) on physics datasets.
    Train {
        /// Dataset files (`lhgd dataset` output); several are concatenated.
        #[arg(long, default_value = "data/ds2/dataset.lhgd", num_args = 1..)]
        data: Vec<PathBuf>,
        #[arg(long, default_value = "assets")]
        assets: PathBuf,
        #[arg(long, default_value = "weights/lhgd")]
        out: PathBuf,
        #[arg(long, value_enum, default_value = "diffusion")]
        model: ModelArg,
        #[arg(long, default_value_t = 30)]
        epochs: usize,
        /// Clouds per batch.
        #[arg(long, default_value_t = 32)]
        batch: usize,
        /// (timestep, noise) draws per cloud and batch.
        #[arg(long, default_value_t = 8)]
        draws: usize,
        #[arg(long, default_value_t = 1e-3)]
        lr: f64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Fraction of samples relabelled "arbitrary" each epoch.
        #[arg(long, default_value_t = 0.25)]
        arbitrary_fraction: f64,
        /// Diffusion steps T.
        #[arg(long, default_value_t = 50)]
        steps: usize,
        #[arg(long, default_value_t = 5)]
        checkpoint_every: usize,
        /// Continue from `<out>/checkpoint`.
        #[arg(long)]
        resume: bool,
        #[arg(long)]
        quiet: bool,
    },
    /// Render the physics demonstrations of one rack (PNG, a panel per hook).
    ShowDemos {
        #[arg(long, default_value = "assets")]
        assets: PathBuf,
        #[arg(long, default_value = "data/ds1/dataset.lhgd")]
        dataset: PathBuf,
        #[arg(long, default_value = "rack_height")]
        rack: String,
        /// Only this hook label.
        #[arg(long)]
        hook: Option<String>,
        #[arg(long, default_value = "demos.png")]
        out: PathBuf,
        #[arg(long, default_value_t = 480)]
        panel_px: u32,
        #[arg(long, default_value_t = 12)]
        max_demos: usize,
    },
    /// Render every rack with a mug hung on each hook (PNG, optional OBJ).
    ShowScene {
        #[arg(long, default_value = "assets")]
        assets: PathBuf,
        #[arg(long, default_value = "scene.png")]
        out: PathBuf,
        /// Also write the scene as one OBJ.
        #[arg(long)]
        obj: Option<PathBuf>,
        /// Only this rack id.
        #[arg(long)]
        rack: Option<String>,
        /// Panel size in pixels.
        #[arg(long, default_value_t = 480)]
        panel_px: u32,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ModelArg {
    Diffusion,
    Regression,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo {
            assets,
            weights,
            mug,
            k,
            steps,
            seed,
            out,
            unknown_mug,
        } => cmd::demo::run(&cmd::demo::Options {
            assets: &assets,
            weights: &weights,
            mug: &mug,
            k,
            steps,
            seed,
            out_png: &out,
            unknown_mug,
        }),
        Command::Eval {
            assets,
            weights,
            trials,
            k,
            seed,
            quick,
            only,
            out,
            report,
        } => cmd::eval::run(&cmd::eval::Options {
            assets: &assets,
            weights: &weights,
            trials: if quick { 1 } else { trials },
            k,
            seed,
            quick,
            only,
            out: &out,
            report: report.as_deref(),
        }),
        Command::Plan {
            assets,
            weights,
            rack,
            mug,
            instruction,
            k,
            seed,
            estimate_pose,
            unknown_mug,
            out,
        } => cmd::plan::run(&cmd::plan::Options {
            assets: &assets,
            weights: &weights,
            rack: &rack,
            mug: &mug,
            instruction: &instruction,
            k,
            seed,
            estimate_pose,
            unknown_mug,
            out: &out,
        }),
        Command::Assets {
            out,
            seed,
            train_mugs,
            unseen_mugs,
            out_of_family_mugs,
        } => cmd::assets::run(&out, seed, train_mugs, unseen_mugs, out_of_family_mugs),
        Command::Dataset {
            assets,
            out,
            demos,
            variant,
            seed,
            samples_per_demo,
            points,
            noise_std,
            partial_view,
            single_view_fraction,
            outliers,
            threads,
            quiet,
        } => {
            if let Some(n) = threads {
                // Only fails if a pool exists already, which cannot happen this early.
                let _ = rayon::ThreadPoolBuilder::new().num_threads(n).build_global();
            }
            cmd::dataset::run(&cmd::dataset::Options {
                assets: &assets,
                out: &out,
                params: lhgd::dataset::demos::DemoParams::new(demos, variant, seed),
                samples_per_demo,
                cloud: lhgd::dataset::samples::CloudOptions {
                    points,
                    noise_std,
                    single_view: single_view_fraction.unwrap_or(if partial_view { 1.0 } else { 0.0 }),
                    outliers,
                },
                quiet,
            })
        }
        Command::Train {
            data,
            assets,
            out,
            model,
            epochs,
            batch,
            draws,
            lr,
            seed,
            arbitrary_fraction,
            steps,
            checkpoint_every,
            resume,
            quiet,
        } => {
            let opts = lhgd::train::TrainOptions {
                data,
                assets,
                out: out.clone(),
                kind: match model {
                    ModelArg::Diffusion => lhgd_engine::model::ModelKind::Diffusion,
                    ModelArg::Regression => lhgd_engine::model::ModelKind::Regression,
                },
                epochs,
                batch,
                draws,
                lr,
                seed,
                arbitrary_fraction,
                train_steps: steps,
                checkpoint_every: checkpoint_every.max(1),
                resume,
                net: lhgd_engine::model::DenoiserConfig::new(),
                quiet,
            };
            lhgd::train::train(&opts).map(|logs| {
                let l = logs.last();
                format!(
                    "trained {} epochs: train loss {:.4}, validation loss {:.4}, {:.0} s\nwrote {}/{{config.json, model.bpk, loss.csv, loss.png}}\n",
                    logs.len(),
                    l.map_or(f64::NAN, |l| l.train),
                    l.map_or(f64::NAN, |l| l.val),
                    l.map_or(0.0, |l| l.seconds),
                    out.display()
                )
            })
        }
        Command::ShowDemos {
            assets,
            dataset,
            rack,
            hook,
            out,
            panel_px,
            max_demos,
        } => cmd::show_scene::run_demos(&cmd::show_scene::DemoView {
            assets: &assets,
            dataset: &dataset,
            rack: &rack,
            hook: hook.as_deref(),
            out_png: &out,
            panel_px,
            max_demos,
        }),
        Command::ShowScene {
            assets,
            out,
            obj,
            rack,
            panel_px,
        } => cmd::show_scene::run(&cmd::show_scene::Options {
            assets: &assets,
            out_png: &out,
            out_obj: obj.as_deref(),
            rack: rack.as_deref(),
            panel_px,
        })
        .map(|t| format!("{t}wrote {}\n", out.display())),
    };
    match result {
        Ok(summary) => {
            print!("{summary}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// A clap value parser for a fraction in [0, 1].
fn fraction(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|e| format!("`{s}` is not a number: {e}"))?;
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{v} is not a fraction in [0, 1]"))
    }
}
