//! `lhgd-daemon --config configs/rack.toml`: see the library for what it does.

use std::process::ExitCode;

use clap::Parser;

#[global_allocator]
static ALLOCATOR: lhgd_daemon::MiMalloc = lhgd_daemon::MiMalloc;

fn main() -> ExitCode {
    lhgd_daemon::run(lhgd_daemon::Cli::parse(), lhgd_daemon::TestHooks::default())
}
