//! `lhgd`: the lab command line.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use lhgd::cmd;
use lhgd_engine::scene::library::{DEFAULT_SEED, DEFAULT_TRAIN_MUGS, DEFAULT_UNSEEN_MUGS};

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
    /// Generate the procedural mugs and racks (OBJ + JSON) from a seed.
    Assets {
        /// Output folder.
        #[arg(long, default_value = "assets")]
        out: PathBuf,
        #[arg(long, default_value_t = DEFAULT_SEED)]
        seed: u64,
        /// Training mugs (the paper uses 10; hundreds make a large family).
        #[arg(long, default_value_t = DEFAULT_TRAIN_MUGS)]
        train_mugs: usize,
        /// Unseen test mugs, from a disjoint region of the parameter space.
        #[arg(long, default_value_t = DEFAULT_UNSEEN_MUGS)]
        unseen_mugs: usize,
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

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Assets {
            out,
            seed,
            train_mugs,
            unseen_mugs,
        } => cmd::assets::run(&out, seed, train_mugs, unseen_mugs),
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
