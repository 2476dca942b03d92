//! `lhgd-daemon`: loads a configuration (weights, racks, GDC models) once and
//! serves goal poses to controller processes over iceoryx2 shared memory.
//!
//! `config` parses and checks the TOML in stages; `convert` maps wire types
//! to engine types; `server` owns the iceoryx2 loop. The binary is a thin
//! `main` over [`run`], so test harnesses can run the same daemon with fault
//! injection switched on (the shipped binary never does).

pub mod config;
pub mod convert;
pub mod server;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, ValueEnum};
use tracing::{error, info, warn};

pub use server::{Stats, TestHooks};

/// The allocator the daemon binaries use: burn allocates per tensor op, and
/// glibc malloc made the network up to 3× slower here (../shared/notes/burn-0.22-cpu.md).
pub use mimalloc::MiMalloc;

/// sysexits(3) codes, so scripts can tell a bad config from a runtime failure.
pub const EX_SOFTWARE: u8 = 70;
pub const EX_UNAVAILABLE: u8 = 69;
pub const EX_CONFIG: u8 = 78;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    Text,
    Json,
}

#[derive(Debug, Clone, Parser)]
#[command(
    name = "lhgd-daemon",
    version,
    about = "LHGD goal-pose daemon: serves ranked goal poses over iceoryx2"
)]
pub struct Cli {
    /// Configuration file (TOML).
    #[arg(long, default_value = "configs/rack.toml")]
    pub config: PathBuf,
    /// Load and validate the configuration and its assets, print a summary, exit.
    #[arg(long)]
    pub check_config: bool,
    /// Log lines as human text or one JSON object per line (stderr).
    #[arg(long, value_enum, default_value = "text")]
    pub log_format: LogFormat,
}

fn init_logging(format: LogFormat) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    use std::io::IsTerminal;
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false);
    let _ = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().flatten_event(true).try_init(),
    };
    // iceoryx2 logs through its own logger; keep its errors, drop its chatter
    // (IOX2_LOG_LEVEL overrides).
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
}

fn is_root() -> bool {
    // The effective uid of this process, from procfs (no libc call needed).
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("Uid:"))
                .and_then(|l| l.split_whitespace().nth(2).map(|u| u == "0"))
        })
        .unwrap_or(false)
}

/// Runs the daemon as the binary does; `hooks` are for test and bench harnesses only.
pub fn run(cli: Cli, hooks: TestHooks) -> ExitCode {
    init_logging(cli.log_format);
    let start = Instant::now();
    let read = config::Config::read(&cli.config);
    // The worker pool must exist before anything (loading included) uses rayon.
    if let Ok(c) = &read
        && c.threads > 0
        && let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(c.threads)
            .build_global()
    {
        warn!("could not set {} worker threads: {e}", c.threads);
    }
    let checked = read.and_then(|c| c.check(&cli.config));
    let mut checked = match checked {
        Ok(c) => c,
        Err(e) => {
            error!("{e}");
            eprintln!("error: {e}");
            return ExitCode::from(EX_CONFIG);
        }
    };
    let c = &checked.config;
    let assets = &checked.pipeline.assets;
    let known = if c.known_mugs.iter().any(|m| m == "*") {
        assets.mugs.len()
    } else {
        c.known_mugs.len()
    };
    if cli.check_config {
        println!(
            "config ok: {} racks ({}), {} known mugs, {} assets, weights {}, service `{}`, K={} (max {}), {} steps, {} threads, loaded in {:.0} ms",
            c.racks.len(),
            c.racks.join(", "),
            known,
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
        return ExitCode::SUCCESS;
    }
    if is_root() {
        warn!(
            "running as root: every process of this user (root) can send requests; run the daemon as the controller's user"
        );
    }
    checked.pipeline.config.inject_gdc_panic_seed = hooks.panic_in_gdc_seed;
    let c = &checked.config;
    let service = c.service.clone();
    let racks = c.racks.join(",");
    let (k, steps, max_batch) = (c.request.default_k, c.diffusion.steps, c.batching.max_batch);
    let mut daemon = server::Daemon::new(checked.pipeline, checked.config, hooks);
    let served = daemon.serve(|| {
        info!(
            service = %service,
            racks = %racks,
            known_mugs = known,
            k,
            steps,
            max_batch,
            load_ms = start.elapsed().as_millis() as u64,
            pid = std::process::id(),
            "ready"
        );
    });
    match served {
        Ok(s) => {
            info!(
                received = s.received,
                sent = s.sent_total(),
                answered = s.sent(lhgd_shared::Status::Ok),
                busy = s.sent(lhgd_shared::Status::Busy),
                deadline_exceeded = s.sent(lhgd_shared::Status::DeadlineExceeded),
                internal = s.sent(lhgd_shared::Status::Internal),
                clients_gone = s.clients_gone,
                batches = s.batches,
                replanned_batches = s.replanned_batches,
                dead_nodes_cleaned = s.dead_nodes_cleaned,
                by_status = %s.by_status(),
                "stopped: services removed"
            );
            ExitCode::SUCCESS
        }
        Err(e @ server::ServeError::AlreadyServing { .. }) => {
            error!("{e}");
            ExitCode::from(EX_UNAVAILABLE)
        }
        Err(e) => {
            error!("{e}");
            ExitCode::from(EX_SOFTWARE)
        }
    }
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
        for name in ["rack.toml", "small.toml", "racks.toml"] {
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
            (&format!("{base}[gdc]\nt_c = 1001\n"), "gdc.t_c"),
            (&format!("{base}[gdc]\ntolerance = -1.0\n"), "gdc.tolerance"),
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

    /// A mug's files in `dir` under a new id, as `lhgd mug import --out` writes them.
    fn user_mug(dir: &Path, from: &str, id: &str) {
        let json = repo().join("assets/mugs").join(format!("{from}.json"));
        let mut mug = lhgd_engine::scene::Mug::load(&json).unwrap();
        mug.meta.id = id.into();
        mug.meta.split = lhgd_engine::scene::mug::MugSplit::User;
        mug.meta.params = None;
        mug.meta.mesh = format!("{id}.obj");
        mug.write(dir).unwrap();
    }

    #[test]
    fn known_mugs_by_path_are_loaded_under_their_ids() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("mine")).unwrap();
        user_mug(&dir.path().join("mine"), "mug_unseen_001", "my_mug");
        user_mug(&dir.path().join("mine"), "mug_unseen_002", "mug_unseen_000");
        let assets = repo().join("assets").display().to_string();
        let weights = repo().join("assets/weights/lhgd").display().to_string();
        let check = |known: &str| {
            let p = dir.path().join("c.toml");
            std::fs::write(
                &p,
                format!(
                    "assets = \"{assets}\"\nweights = \"{weights}\"\nracks = [\"rack_height\"]\nknown_mugs = {known}\n"
                ),
            )
            .unwrap();
            Config::read(&p)?.check(&p)
        };
        // Relative to the config file, alone or beside "*".
        let c = check("[\"mine/my_mug.json\"]").unwrap();
        assert_eq!(c.config.known_mugs, ["my_mug"]);
        assert_eq!(c.pipeline.assets.mug("my_mug").unwrap().meta.id, "my_mug");
        let c = check("[\"*\", \"mine/my_mug.json\"]").unwrap();
        assert!(c.pipeline.assets.mug("my_mug").is_ok());
        // An id that another mug has, and a file that is not there.
        let err = check("[\"mine/mug_unseen_000.json\"]").err().unwrap().to_string();
        assert!(
            err.contains("known_mugs") && err.contains("already taken"),
            "{err}"
        );
        let err = check("[\"mine/nope.json\"]").err().unwrap().to_string();
        assert!(err.contains("nope.json"), "{err}");
    }

    #[test]
    fn racks_by_path_are_served_by_a_rack_general_model_only() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("mine")).unwrap();
        // A held-out rack's files under a new id, as `lhgd rack import --out` writes them.
        let lib = lhgd_engine::scene::AssetLibrary::load(&repo().join("assets")).unwrap();
        let mut rack = lib.load_family_rack("rack_unseen_001").unwrap();
        rack.meta.id = "my_rack".into();
        rack.meta.mesh = "my_rack.obj".into();
        rack.meta.params = None;
        rack.meta.split = lhgd_engine::scene::rack_family::RackSplit::User;
        rack.write(&dir.path().join("mine")).unwrap();
        let assets = repo().join("assets").display().to_string();
        let check = |weights: &str, racks: &str| {
            let p = dir.path().join("c.toml");
            let weights = repo().join("assets/weights").join(weights).display().to_string();
            std::fs::write(
                &p,
                format!("assets = \"{assets}\"\nweights = \"{weights}\"\nracks = {racks}\n"),
            )
            .unwrap();
            Config::read(&p)?.check(&p)
        };
        let c = check(
            "lhgd_racks",
            "[\"rack_height\", \"rack_unseen_002\", \"mine/my_rack.json\"]",
        )
        .unwrap();
        assert_eq!(c.pipeline.racks(), ["rack_height", "rack_unseen_002", "my_rack"]);
        // The paper's model has no embedding for a hook it never saw.
        let err = check("lhgd", "[\"mine/my_rack.json\"]")
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("my_rack") && err.contains("rack-general"), "{err}");
        let err = check("lhgd_racks", "[\"mine/nope.json\"]")
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("nope.json"), "{err}");
        let err = check(
            "lhgd_racks",
            "[\"rack_height\", \"mine/my_rack.json\", \"mine/my_rack.json\"]",
        )
        .err()
        .unwrap()
        .to_string();
        assert!(err.contains("served twice"), "{err}");
    }
}
