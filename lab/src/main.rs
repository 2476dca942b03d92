//! `lhgd`: the lab command line. Each subcommand's flags are its module's
//! `Args` (`lhgd::cmd`), whose doc states the grammar they share.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// burn allocates per tensor op; mimalloc is ~3× faster than glibc's malloc for it.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;
use lhgd::cmd;

#[derive(Parser)]
#[command(
    name = "lhgd",
    version,
    about = "LHGD lab: assets, physics datasets, training, evaluation and one-off queries",
    after_help = "`--out` is a folder for every command; `--weights` is one model's folder.\n\
                  With no flags the commands chain: assets -> dataset -> train -> eval/demo."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// End to end: plan goal poses for every instruction of every rack, check them
    /// (success test, physics drop test) and render the best (demo.png).
    Demo(cmd::demo::Args),
    /// The paper's experiments: Tables I-III, Fig. 9 and robustness rows, as
    /// EVAL.md + eval.json + fig9.png in --out.
    Eval(cmd::eval::Args),
    /// One query: ranked candidates as a table, the scene as plan.png (and plan.obj).
    Plan(cmd::plan::Args),
    /// Generate the procedural mugs and racks (OBJ + JSON) from a seed.
    Assets(cmd::assets::Args),
    /// Physics-made demonstrations and training samples (Dataset 1 or 2).
    Dataset(cmd::dataset::Args),
    /// Train the denoiser (or the regression baseline) on physics datasets.
    Train(cmd::train::Args),
    /// Your own mug: `lhgd mug import my_mug.stl` makes it a known mug.
    Mug(cmd::mug::Args),
    /// Your own rack: `lhgd rack import my_rack.obj` (hooks listed in my_rack.hooks.json)
    /// makes it a rack a rack-general model serves; `lhgd rack example` writes one to try.
    Rack(cmd::rack::Args),
    /// Render the physics demonstrations of one rack (demos.png, a panel per hook).
    ShowDemos(cmd::show_scene::DemoView),
    /// Render every rack with a mug hung on each hook (scene.png, optional scene.obj).
    ShowScene(cmd::show_scene::Args),
}

fn main() -> ExitCode {
    let result = match Cli::parse().command {
        Command::Demo(a) => cmd::demo::run(&a),
        Command::Eval(a) => cmd::eval::run(&a),
        Command::Plan(a) => cmd::plan::run(&a),
        Command::Assets(a) => cmd::assets::run(&a),
        Command::Dataset(a) => cmd::dataset::run(&a),
        Command::Train(a) => cmd::train::run(&a),
        Command::Mug(a) => cmd::mug::run(&a),
        Command::Rack(a) => cmd::rack::run(&a),
        Command::ShowDemos(a) => cmd::show_scene::run_demos(&a),
        Command::ShowScene(a) => cmd::show_scene::run(&a),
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
