//! Real-process harness: start a daemon on a private service, wait for its
//! `ready` line, signal it, collect its log; run client processes.
//!
//! Each daemon gets a unique service name, so tests run in parallel without
//! meeting each other's iceoryx2 services.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::repo_root;

/// Waits ≤ `timeout` for `child` (spawned with a piped stdout) to print the
/// line `want`; panics if it does not (or exits first).
pub fn wait_for_stdout_line(child: &mut Child, want: &str, timeout: Duration) {
    let out = child.stdout.take().expect("the child's stdout is piped");
    let (tx, rx) = mpsc::channel();
    let want_owned = want.to_string();
    std::thread::spawn(move || {
        for line in BufReader::new(out).lines() {
            let Ok(line) = line else { break };
            if line.trim() == want_owned {
                let _ = tx.send(());
                break;
            }
        }
    });
    if rx.recv_timeout(timeout).is_err() {
        let _ = child.kill();
        panic!("the child did not print `{want}` within {timeout:?}");
    }
}

/// A unique service name for one test.
pub fn unique_service(tag: &str) -> String {
    use std::sync::atomic::{AtomicU32, Ordering};
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "lhgd-test/{tag}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// Writes `configs/small.toml` with absolute paths, the given `service` and
/// text replacements `(from, to)` applied.
pub fn small_config(dir: &Path, service: &str, overrides: &[(&str, &str)]) -> PathBuf {
    write_config("small.toml", dir, service, overrides)
}

/// Writes a copy of `configs/<base>` into `dir` with absolute paths, the
/// given `service` and text replacements `(from, to)` applied.
pub fn write_config(base: &str, dir: &Path, service: &str, overrides: &[(&str, &str)]) -> PathBuf {
    let root = repo_root();
    let mut text = std::fs::read_to_string(root.join("configs").join(base))
        .unwrap_or_else(|e| panic!("configs/{base}: {e}"));
    text = text
        .replace(
            "\"../assets/weights/lhgd\"",
            &format!("{:?}", root.join("assets/weights/lhgd").display().to_string()),
        )
        .replace(
            "\"../assets\"",
            &format!("{:?}", root.join("assets").display().to_string()),
        );
    for (from, to) in overrides {
        assert!(text.contains(from), "configs/{base} has no `{from}`");
        text = text.replace(from, to);
    }
    let text: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("service ="))
        .map(|l| format!("{l}\n"))
        .collect();
    let text = format!("service = {service:?}\n{text}");
    let p = dir.join(format!("{}.toml", service.replace('/', "_")));
    std::fs::write(&p, text).unwrap();
    p
}

/// A Zenoh locator on 127.0.0.1 whose TCP port is free right now (the
/// gateway started next binds it).
pub fn free_loopback_locator() -> String {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port on 127.0.0.1")
        .port();
    format!("tcp/127.0.0.1:{port}")
}

/// Starts gateway binary `exe` in front of the daemon serving `service`, on
/// Zenoh key `key` at `locator`, with `extra` flags, and waits for `ready`.
pub fn start_gateway(
    exe: &Path,
    service: &str,
    key: &str,
    locator: &str,
    extra: &[&str],
    timeout: Duration,
) -> DaemonProcess {
    let args: Vec<String> = ["--service", service, "--key", key, "--listen", locator]
        .iter()
        .chain(extra)
        .map(|s| s.to_string())
        .collect();
    DaemonProcess::start_args(exe, &args, service, timeout)
}

/// What the daemon's stderr reader reports.
enum LogEvent {
    /// The `ready` line was read.
    Ready,
    /// Its stderr closed: every line is in the log.
    Closed,
}

/// A running daemon process and its collected stderr.
pub struct DaemonProcess {
    pub child: Child,
    pub service: String,
    log: Arc<Mutex<Vec<String>>>,
    events: mpsc::Receiver<LogEvent>,
}

impl DaemonProcess {
    /// Starts `exe --config config extra…` and waits (≤ `timeout`) for `ready`.
    pub fn start(
        exe: &Path,
        config: &Path,
        service: &str,
        extra: &[&str],
        timeout: Duration,
    ) -> DaemonProcess {
        let mut args = vec!["--config".to_string(), config.display().to_string()];
        args.extend(extra.iter().map(|s| s.to_string()));
        Self::start_args(exe, &args, service, timeout)
    }

    /// Starts `exe args…` (a daemon or a gateway: any process that logs a
    /// `ready` line on stderr) and waits (≤ `timeout`) for that line.
    pub fn start_args(exe: &Path, args: &[String], service: &str, timeout: Duration) -> DaemonProcess {
        let mut child = Command::new(exe)
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("spawning {}: {e}", exe.display()));
        let log = Arc::new(Mutex::new(Vec::new()));
        let (tx, rx) = mpsc::channel();
        let stderr = child.stderr.take().unwrap();
        let sink = log.clone();
        // Keep reading: a daemon blocked on a full stderr pipe would look hung.
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let ready = line.contains(" ready") || line.contains("\"ready\"");
                sink.lock().unwrap().push(line);
                if ready {
                    let _ = tx.send(LogEvent::Ready);
                }
            }
            let _ = tx.send(LogEvent::Closed);
        });
        let d = DaemonProcess {
            child,
            service: service.to_string(),
            log,
            events: rx,
        };
        Self::wait_ready(d, Instant::now(), timeout)
    }

    fn wait_ready(mut d: DaemonProcess, start: Instant, timeout: Duration) -> DaemonProcess {
        use wait_timeout::ChildExt;
        match d.events.recv_timeout(timeout) {
            Ok(LogEvent::Ready) => d,
            // Stderr closed before `ready`: the daemon is exiting.
            Ok(LogEvent::Closed) | Err(mpsc::RecvTimeoutError::Disconnected) => {
                let left = timeout
                    .saturating_sub(start.elapsed())
                    .max(Duration::from_secs(5));
                match d.child.wait_timeout(left).unwrap() {
                    Some(status) => {
                        panic!("daemon exited with {status} before ready:\n{}", d.log_text())
                    }
                    None => {
                        let _ = d.child.kill();
                        panic!("daemon closed stderr before ready:\n{}", d.log_text())
                    }
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {
                let _ = d.child.kill();
                panic!("daemon not ready after {timeout:?}:\n{}", d.log_text());
            }
        }
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    pub fn log_text(&self) -> String {
        self.log.lock().unwrap().join("\n")
    }

    /// Sends a signal by name (`TERM`, `INT`, `KILL`) with kill(1).
    pub fn signal(&self, name: &str) {
        let ok = Command::new("kill")
            .arg(format!("-{name}"))
            .arg(self.pid().to_string())
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        assert!(ok, "kill -{name} {} failed", self.pid());
    }

    /// Waits ≤ `timeout` for the exit; kills and panics on a hang.
    /// Returns once the log holds every line the daemon wrote.
    pub fn wait_exit(&mut self, timeout: Duration) -> ExitStatus {
        use wait_timeout::ChildExt;
        let start = Instant::now();
        let Some(status) = self.child.wait_timeout(timeout).unwrap() else {
            let _ = self.child.kill();
            panic!("daemon did not exit within {timeout:?}:\n{}", self.log_text());
        };
        // The reader ends at the end of stderr, which the exit closes.
        let left = timeout
            .saturating_sub(start.elapsed())
            .max(Duration::from_secs(5));
        let deadline = Instant::now() + left;
        loop {
            match self
                .events
                .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            {
                Ok(LogEvent::Closed) | Err(mpsc::RecvTimeoutError::Disconnected) => return status,
                Ok(LogEvent::Ready) => continue,
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    panic!("the daemon exited ({status}) but its stderr stayed open {left:?}")
                }
            }
        }
    }

    /// Resident memory of the daemon, KiB (from /proc).
    pub fn rss_kib(&self) -> u64 {
        rss_kib(self.pid())
    }
}

impl Drop for DaemonProcess {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Resident memory of a process, KiB; 0 if it is gone.
pub fn rss_kib(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        })
        .unwrap_or(0)
}

/// iceoryx2 files whose names mention `service`'s hash are hard to predict;
/// this lists every shm/iceoryx2 entry that contains `needle` in its name.
pub fn iceoryx2_files_containing(needle: &str) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for dir in ["/dev/shm", "/tmp/iceoryx2/services", "/tmp/iceoryx2/nodes"] {
        if let Ok(entries) = std::fs::read_dir(dir) {
            for e in entries.flatten() {
                let p = e.path();
                if p.to_string_lossy().contains(needle) {
                    found.push(p);
                }
            }
        }
    }
    found
}

/// Runs a client process to completion (≤ `timeout`): (status, stdout, stderr).
pub fn run_client(exe: &Path, args: &[String], timeout: Duration) -> (ExitStatus, String, String) {
    let child = Command::new(exe)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("spawning {}: {e}", exe.display()));
    let pid = child.id();
    let (tx, rx) = mpsc::channel();
    // wait_with_output drains both pipes, so a chatty client cannot block.
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    match rx.recv_timeout(timeout) {
        Ok(out) => {
            let out = out.unwrap();
            (
                out.status,
                String::from_utf8_lossy(&out.stdout).into_owned(),
                String::from_utf8_lossy(&out.stderr).into_owned(),
            )
        }
        Err(_) => {
            let _ = Command::new("kill").arg("-KILL").arg(pid.to_string()).status();
            panic!("client {args:?} hung for {timeout:?}");
        }
    }
}
