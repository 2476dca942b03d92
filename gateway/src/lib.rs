//! lhgd-gateway: a Zenoh queryable that forwards each query to the local
//! `lhgd-daemon` through `lhgd-client` and replies with its answer.
//!
//! - [`forward`]: one request frame in, one response frame out — decoding,
//!   the version check, the daemon connection and the mapping of every
//!   failure to a wire status. No Zenoh in it.
//! - [`dispatch`]: which worker takes a query (the most recently idle one,
//!   so that light load keeps one daemon connection), and the bounded backlog.
//! - [`serve`]: the Zenoh session (peer mode, listening only where told),
//!   the queryable and its bounded queue, the worker threads, the
//!   liveliness token clients check on connect, and the signal loop.
//!
//! The gateway is a process of its own, not a mode of the daemon: the
//! daemon stays free of Zenoh's runtime and of any network socket (its
//! trust boundary is the host), a gateway can be restarted, upgraded or
//! left out without touching the planner, and it is just one more iceoryx2
//! client to the daemon, so batching, isolation and deadlines apply to
//! remote requests exactly as to local ones.

pub mod dispatch;
pub mod forward;
pub mod serve;

use std::path::PathBuf;
use std::time::Duration;

pub use serve::{GatewayError, run};

/// The `lhgd-gateway` binary: parse the command line, log to stderr, run.
pub fn main() -> std::process::ExitCode {
    use clap::Parser;
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
    match run(&cli.settings()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Command line of `lhgd-gateway`.
#[derive(Debug, clap::Parser)]
#[command(
    name = "lhgd-gateway",
    about = "Serve lhgd-daemon's goal poses to other hosts over Zenoh"
)]
pub struct Cli {
    /// The local daemon's iceoryx2 service (its config's `service`).
    #[arg(long, default_value = lhgd_shared::DEFAULT_SERVICE)]
    pub service: String,
    /// Zenoh key expression to serve; default `lhgd/<hostname>/goal_pose`.
    #[arg(long)]
    pub key: Option<String>,
    /// Zenoh locators to listen on (repeatable). Default: loopback only.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    pub listen: Vec<String>,
    /// Zenoh locators to connect to (repeatable), e.g. a site's Zenoh
    /// router that controllers reach the gateway through. Default: none.
    #[arg(long)]
    pub connect: Vec<String>,
    /// A Zenoh JSON5 config file (TLS, access control); `mode`, `listen`,
    /// `connect` and multicast scouting are set on top of it from these flags.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Requests forwarded at once (each worker is one daemon client; the
    /// daemon batches them).
    #[arg(long, default_value_t = 4)]
    pub workers: usize,
    /// Queries waiting while every worker is busy; beyond it they are
    /// answered `Busy`.
    #[arg(long, default_value_t = 64)]
    pub queue: usize,
    /// Longest wait for the daemon's answer to one request, ms (the
    /// request's own deadline, if sooner, is enforced by the daemon).
    #[arg(long, default_value_t = 10_000)]
    pub timeout_ms: u64,
}

/// What the gateway runs with (the command line, resolved).
#[derive(Debug, Clone)]
pub struct Settings {
    pub service: String,
    pub key: String,
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    pub zenoh_config: Option<PathBuf>,
    pub workers: usize,
    pub queue: usize,
    pub timeout: Duration,
}

impl Cli {
    pub fn settings(&self) -> Settings {
        Settings {
            service: self.service.clone(),
            key: self.key.clone().unwrap_or_else(default_key),
            listen: self.listen.clone(),
            connect: self.connect.clone(),
            zenoh_config: self.zenoh_config.clone(),
            workers: self.workers.max(1),
            queue: self.queue.max(1),
            timeout: Duration::from_millis(self.timeout_ms.max(1)),
        }
    }
}

/// `lhgd/<hostname>/goal_pose`, the hostname cut to key-safe characters.
pub fn default_key() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    format!("lhgd/{}/goal_pose", key_safe(host.trim()))
}

/// A hostname as one Zenoh key chunk: `[A-Za-z0-9._-]`, others become `_`.
fn key_safe(host: &str) -> String {
    let s: String = host
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() { "localhost".into() } else { s }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[test]
    fn the_defaults_listen_on_loopback_only() {
        let s = Cli::parse_from(["lhgd-gateway"]).settings();
        assert_eq!(s.listen, ["tcp/127.0.0.1:7447"]);
        assert!(s.connect.is_empty());
        let c = serve::session_config(&s).unwrap();
        assert_eq!(c.get_json("mode").unwrap(), "\"peer\"");
        assert_eq!(
            c.get_json("listen/endpoints").unwrap(),
            r#"["tcp/127.0.0.1:7447"]"#
        );
        assert_eq!(c.get_json("connect/endpoints").unwrap(), "[]");
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(s.service, lhgd_shared::DEFAULT_SERVICE);
        assert!(
            s.key.starts_with("lhgd/") && s.key.ends_with("/goal_pose"),
            "{}",
            s.key
        );
    }

    #[test]
    fn a_hostname_becomes_one_key_chunk() {
        assert_eq!(key_safe("planner-1.lab"), "planner-1.lab");
        assert_eq!(key_safe("a/b*c"), "a_b_c");
        assert_eq!(key_safe(""), "localhost");
    }
}
