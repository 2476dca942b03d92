//! `lhgd-daemon`: loads a configuration and its assets, checks them in stages.
//!
//! Serving goal poses over iceoryx2 arrives with issue #7; until then the
//! binary checks configurations (`--check-config`) and refuses to pretend to
//! serve: without the flag it exits with EX_UNAVAILABLE and says so.

mod config;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::Parser;

/// sysexits(3) codes, so scripts can tell a bad config from a missing feature.
const EX_UNAVAILABLE: u8 = 69;
const EX_CONFIG: u8 = 78;

#[derive(Parser)]
#[command(name = "lhgd-daemon", version, about = "LHGD goal-pose daemon")]
struct Cli {
    /// Configuration file (TOML).
    #[arg(long, default_value = "configs/rack.toml")]
    config: PathBuf,
    /// Load and validate the configuration and its assets, print a summary, exit.
    #[arg(long)]
    check_config: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let start = Instant::now();
    let checked = config::Config::read(&cli.config).and_then(|c| c.check(&cli.config));
    let checked = match checked {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EX_CONFIG);
        }
    };
    let c = &checked.config;
    let assets = &checked.pipeline.assets;
    println!(
        "config ok: {} racks ({}), {} known mugs, {} assets, weights {}, service `{}`, K={} (max {}), {} steps, {} threads, loaded in {:.0} ms",
        c.racks.len(),
        c.racks.join(", "),
        if c.known_mugs == ["*"] {
            assets.mugs.len()
        } else {
            c.known_mugs.len()
        },
        assets.mugs.len() + assets.racks.len(),
        c.weights.display(),
        c.service,
        c.request.default_k,
        c.request.max_k,
        c.diffusion.steps,
        if c.threads == 0 {
            "all".to_string()
        } else {
            c.threads.to_string()
        },
        start.elapsed().as_secs_f64() * 1e3
    );
    if cli.check_config {
        return ExitCode::SUCCESS;
    }
    eprintln!(
        "error: serving over iceoryx2 is not built yet (issue #7); this build only checks configurations \
         — run with --check-config"
    );
    ExitCode::from(EX_UNAVAILABLE)
}

#[cfg(test)]
mod tests {
    use super::config::*;
    use std::path::Path;

    fn repo() -> &'static Path {
        Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
    }

    #[test]
    fn shipped_configs_pass_every_stage() {
        for name in ["rack.toml", "small.toml"] {
            let p = repo().join("configs").join(name);
            let c = Config::read(&p).unwrap();
            let checked = c.check(&p).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(!checked.config.racks.is_empty());
        }
    }

    fn check_text(text: &str) -> Result<Checked, ConfigError> {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.toml");
        std::fs::write(
            &p,
            text.replace("ASSETS", &repo().join("assets").display().to_string()),
        )
        .unwrap();
        Config::read(&p)?.check(&p)
    }

    #[test]
    fn each_bad_config_names_its_key() {
        let base = "assets = \"ASSETS\"\nracks = [\"rack_height\"]\n";
        let cases = [
            ("assets = \"ASSETS\"\nracks = []\n", "`racks`"),
            (&format!("{base}[request]\nmax_k = 0\n"), "request.max_k"),
            (
                &format!("{base}[request]\ndefault_k = 100\n"),
                "request.default_k",
            ),
            (&format!("{base}[gdc]\nt_c = 0\n"), "gdc.t_c"),
            (
                &format!("{base}[batching]\nmax_batch = 8\nqueue_bound = 2\n"),
                "batching.queue_bound",
            ),
            (
                &format!("{base}[iceoryx2]\nmax_clients = 10\nmax_nodes = 5\n"),
                "iceoryx2.max_nodes",
            ),
            (&format!("{base}bogus = 1\n"), "unknown field `bogus`"),
            (
                "assets = \"ASSETS\"\nracks = [\"rack_red\"]\n",
                "unknown rack `rack_red`",
            ),
            (
                "assets = \"ASSETS\"\nracks = [\"rack_height\"]\nknown_mugs = [\"nope\"]\n",
                "unknown mug `nope`",
            ),
            (
                "assets = \"/nonexistent\"\nracks = [\"rack_height\"]\n",
                "index.json",
            ),
            (
                "assets = \"ASSETS\"\nweights = \"/nonexistent\"\nracks = [\"rack_height\"]\n",
                "weights folder not found",
            ),
        ];
        for (text, needle) in cases {
            let err = check_text(text)
                .err()
                .unwrap_or_else(|| panic!("accepted:\n{text}"))
                .to_string();
            assert!(err.contains(needle), "expected `{needle}` in: {err}");
        }
    }
}
