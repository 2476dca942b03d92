//! `lhgd-daemon --config configs/rack.toml`: see the library for what it does.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    lhgd_daemon::run(lhgd_daemon::Cli::parse(), lhgd_daemon::TestHooks::default())
}
