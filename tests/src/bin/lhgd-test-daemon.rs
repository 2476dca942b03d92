//! The daemon exactly as shipped (`lhgd_daemon::run`), plus one test-only
//! flag to inject a panic into batches. Lives here, not in the daemon crate,
//! so the shipped binary has no fault-injection switch at all.

use std::process::ExitCode;

use clap::Parser;

#[global_allocator]
static ALLOCATOR: lhgd_daemon::MiMalloc = lhgd_daemon::MiMalloc;

#[derive(Parser)]
struct TestCli {
    #[command(flatten)]
    daemon: lhgd_daemon::Cli,
    /// Panic inside any batch holding a request with this seed (outside the
    /// pipeline's per-query guards: the daemon must re-plan the batch).
    #[arg(long)]
    inject_panic_seed: Option<u64>,
    /// Panic inside the GDC stage of the request with this seed.
    #[arg(long)]
    inject_gdc_panic_seed: Option<u64>,
}

fn main() -> ExitCode {
    let cli = TestCli::parse();
    lhgd_daemon::run(
        cli.daemon,
        lhgd_daemon::TestHooks {
            panic_on_seed: cli.inject_panic_seed,
            panic_in_gdc_seed: cli.inject_gdc_panic_seed,
            ipc_only: false,
        },
    )
}
