//! The daemon for the end-to-end benchmark: `lhgd_daemon::run` unchanged,
//! or with `--ipc-only` (fixed answers, no planning: transport cost alone),
//! or `--uds PATH` (the Unix-socket + bincode baseline on the same pipeline).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;

#[global_allocator]
static ALLOCATOR: lhgd_daemon::MiMalloc = lhgd_daemon::MiMalloc;

#[derive(Parser)]
struct BenchCli {
    #[command(flatten)]
    daemon: lhgd_daemon::Cli,
    /// Answer with fixed K-candidate answers instead of planning.
    #[arg(long)]
    ipc_only: bool,
    /// Serve the UDS + bincode baseline on this socket instead of iceoryx2.
    #[arg(long)]
    uds: Option<PathBuf>,
}

fn main() -> ExitCode {
    let cli = BenchCli::parse();
    let hooks = lhgd_daemon::TestHooks {
        ipc_only: cli.ipc_only,
        ..lhgd_daemon::TestHooks::default()
    };
    let Some(path) = cli.uds else {
        return lhgd_daemon::run(cli.daemon, hooks);
    };
    let checked =
        lhgd_daemon::config::Config::read(&cli.daemon.config).and_then(|c| c.check(&cli.daemon.config));
    let checked = match checked {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(lhgd_daemon::EX_CONFIG);
        }
    };
    let pipeline = (!cli.ipc_only).then_some(&checked.pipeline);
    match lhgd_benches::uds::serve(&path, pipeline, || eprintln!("uds ready on {}", path.display())) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(lhgd_daemon::EX_SOFTWARE)
        }
    }
}
