//! Fault tests of issue #10 with real processes: a flood of malformed
//! requests, 100 clients killed mid-request, a full queue, a soak with RSS
//! sampled. Each loop is bounded and stops by itself.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use lhgd_client::{Client, ClientConfig, ClientError};
use lhgd_tests::clients::mug_query;
use lhgd_tests::harness::{DaemonProcess, run_client, small_config, unique_service, wait_for_stdout_line};

const DAEMON: &str = env!("CARGO_BIN_EXE_lhgd-test-daemon");
const CLIENT: &str = env!("CARGO_BIN_EXE_lhgd-test-client");

fn start(tag: &str, overrides: &[(&str, &str)]) -> (tempfile::TempDir, DaemonProcess) {
    let dir = tempfile::tempdir().unwrap();
    let service = unique_service(tag);
    let config = small_config(dir.path(), &service, overrides);
    let d = DaemonProcess::start(Path::new(DAEMON), &config, &service, &[], Duration::from_secs(60));
    (dir, d)
}

fn args(service: &str, extra: &[&str]) -> Vec<String> {
    ["--service", service]
        .iter()
        .chain(extra)
        .map(|s| s.to_string())
        .collect()
}

fn summary(out: &str) -> serde_json::Value {
    serde_json::from_str(out.lines().last().unwrap_or("")).unwrap_or_else(|e| panic!("{e}: {out}"))
}

fn stop(mut d: DaemonProcess) -> String {
    d.signal("TERM");
    assert!(d.wait_exit(Duration::from_secs(30)).success(), "{}", d.log_text());
    d.log_text()
}

/// The per-status counts of the daemon's JSON `stopped` line.
fn daemon_counts(log: &str) -> std::collections::BTreeMap<String, u64> {
    let line = log
        .lines()
        .find(|l| l.contains("stopped: services removed"))
        .unwrap_or_else(|| panic!("no summary line:\n{log}"));
    let v: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"));
    let by = v["by_status"].as_str().unwrap_or_else(|| panic!("{line}"));
    by.split_whitespace()
        .filter(|p| *p != "none")
        .map(|p| {
            let (k, n) = p.split_once('=').unwrap_or_else(|| panic!("{by}"));
            (k.to_string(), n.parse().unwrap())
        })
        .collect()
}

#[test]
fn a_poisoning_client_never_fails_another_clients_requests_and_every_answer_is_counted() {
    let dir = tempfile::tempdir().unwrap();
    let service = unique_service("poison");
    let config = small_config(dir.path(), &service, &[]);
    let d = DaemonProcess::start(
        Path::new(DAEMON),
        &config,
        &service,
        &["--log-format", "json"],
        Duration::from_secs(60),
    );
    // Client A: 10 200 requests, every 51st valid — 10 000 malformed ones
    // cycling through every case of `Malformation` (finite extremes, unknown
    // listener ids, past deadlines, unestimable poses included). Client B,
    // at the same time: only valid requests, batched with A's.
    let started = std::time::Instant::now();
    let (poison, valid) = std::thread::scope(|s| {
        let poison = s.spawn(|| {
            run_client(
                Path::new(CLIENT),
                &args(
                    &service,
                    &[
                        "--mode",
                        "mixed",
                        "--requests",
                        "10200",
                        "--valid-every",
                        "51",
                        "--seed",
                        "3",
                    ],
                ),
                Duration::from_secs(600),
            )
        });
        let valid = s.spawn(|| {
            run_client(
                Path::new(CLIENT),
                &args(&service, &["--mode", "valid", "--requests", "100", "--seed", "9"]),
                Duration::from_secs(600),
            )
        });
        (poison.join().unwrap(), valid.join().unwrap())
    });
    let (status, out, err) = poison;
    assert!(status.success(), "{out}\n{err}");
    let p = summary(&out);
    assert_eq!(p["wrong_status"], 0, "{p}");
    assert_eq!(p["ok"], 200, "{p}");
    assert_eq!(p["invalid"], 0, "{p}");
    let rejected: u64 = p["statuses"]
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(rejected, 10_000, "{p}");
    let (status, out, err) = valid;
    assert!(status.success(), "{out}\n{err}");
    let v = summary(&out);
    assert_eq!(v["ok"], 100, "the valid client got a non-Ok answer: {v}");
    assert_eq!(v["invalid"], 0, "{v}");
    let log = stop(d);
    let seconds = started.elapsed().as_secs() + 1;
    // The daemon's counters equal the answers the clients received, per status.
    let mut received: std::collections::BTreeMap<String, u64> = p["statuses"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, n)| (k.clone(), n.as_u64().unwrap()))
        .collect();
    received.insert("Ok".into(), 300);
    assert_eq!(
        daemon_counts(&log),
        received,
        "daemon counters vs answers received"
    );
    assert!(!received.contains_key("Internal"), "{received:?}");
    // Rejections are logged rate-limited — at most one line per status and
    // second the run lasted (on a slow machine that is more lines, never one
    // per rejection) — not one line each.
    let lines = log.lines().filter(|l| l.contains("rejected:")).count() as u64;
    let statuses = received.len() as u64 - 1;
    assert!(
        lines <= statuses * (seconds + 1) && lines < 10_000,
        "{lines} rejection lines for 10 000 rejections of {statuses} statuses in {seconds} s"
    );
    assert!(log.contains("\"received\":10300"), "{log}");
}

#[test]
fn a_hundred_clients_killed_mid_request_leave_the_daemon_serving_with_bounded_memory() {
    let (_dir, d) = start(
        "massacre",
        &[
            ("max_clients = 8", "max_clients = 24"),
            ("max_nodes = 16", "max_nodes = 48"),
        ],
    );
    // Warm up, then take the baseline RSS.
    let (st, out, _) = run_client(
        Path::new(CLIENT),
        &args(&d.service, &["--requests", "3"]),
        Duration::from_secs(120),
    );
    assert!(st.success(), "{out}");
    let rss0 = d.rss_kib();
    let mut killed = 0;
    for wave in 0..10 {
        let hangers: Vec<_> = (0..10)
            .map(|i| {
                Command::new(CLIENT)
                    .args(args(
                        &d.service,
                        &[
                            "--mode",
                            "send-and-hang",
                            "--seed",
                            &(wave * 10 + i + 1).to_string(),
                        ],
                    ))
                    .stdout(Stdio::piped())
                    .stderr(Stdio::null())
                    .spawn()
                    .unwrap()
            })
            .collect();
        for mut h in hangers {
            wait_for_stdout_line(&mut h, "sent", Duration::from_secs(60));
            h.kill().unwrap(); // SIGKILL
            h.wait().unwrap();
            killed += 1;
        }
    }
    assert_eq!(killed, 100);
    // The dead are reclaimed (by the daemon's 1 s housekeeping or by the next
    // client's connect, whichever comes first); the others are served as before.
    let (st, out, err) = run_client(
        Path::new(CLIENT),
        &args(&d.service, &["--requests", "10", "--seed", "77"]),
        Duration::from_secs(120),
    );
    assert!(st.success(), "{out}\n{err}");
    assert_eq!(summary(&out)["ok"], 10, "{out}");
    let rss1 = d.rss_kib();
    eprintln!("100 clients SIGKILLed mid-request: daemon RSS {rss0} KiB before, {rss1} KiB after");
    assert!(
        rss1 < rss0 + 64 * 1024,
        "RSS grew from {rss0} KiB to {rss1} KiB after 100 dead clients"
    );
    let log = stop(d);
    assert!(
        log.contains("reclaimed resources of dead clients") || log.contains("dead_nodes_cleaned="),
        "{log}"
    );
    assert!(!log.contains("panicked"), "{log}");
}

/// The overload figure of docs/RELIABILITY.md: 4 clients × up to 4 requests
/// in flight against `queue_bound = 4`, one request planned at a time. Up to
/// the bound nothing is refused (the queue can hold every request); beyond
/// it the surplus is answered `Busy` at once, and every request is answered.
#[test]
fn a_full_queue_answers_busy_and_serves_the_rest() {
    let (_dir, d) = start(
        "busy",
        &[
            ("max_batch = 2", "max_batch = 1"),
            ("queue_bound = 8", "queue_bound = 4"),
        ],
    );
    let clients: Vec<Client> = (0..4)
        .map(|_| {
            Client::connect(&ClientConfig {
                service: d.service.clone(),
                timeout: Duration::from_secs(60),
                max_points: 2048,
                ..ClientConfig::default()
            })
            .unwrap()
        })
        .collect();
    let (mut total_ok, mut total_busy) = (0, 0);
    let mut figure = Vec::new();
    for (round, in_flight) in [1usize, 2, 4, 8, 16].into_iter().enumerate() {
        let inflight: Vec<_> = (0..in_flight)
            .map(|i| {
                let c = &clients[i % clients.len()];
                (c, c.submit(&mug_query((round * 100 + i) as u64, 512, 4)).unwrap())
            })
            .collect();
        let (mut ok, mut busy) = (0, 0);
        for (c, f) in inflight {
            match f.wait(c) {
                Ok(a) => {
                    assert_eq!(a.candidates.len(), 4);
                    ok += 1;
                }
                Err(ClientError::Busy { message }) => {
                    assert!(message.contains("queue_bound"), "{message}");
                    busy += 1;
                }
                Err(e) => panic!("{e}"),
            }
        }
        assert_eq!(ok + busy, in_flight, "every request is answered");
        if in_flight <= 4 {
            assert_eq!(busy, 0, "{in_flight} in flight fit a queue of 4");
        }
        figure.push(format!("{in_flight} in flight: {ok} served, {busy} Busy"));
        total_ok += ok;
        total_busy += busy;
    }
    eprintln!("overload (queue_bound 4, max_batch 1): {}", figure.join("; "));
    assert!(
        total_busy > 0,
        "no Busy with 16 in flight against queue_bound = 4"
    );
    assert!(total_ok >= 5 + 4, "only {total_ok} served");
    drop(clients);
    let log = stop(d);
    assert!(log.contains(&format!("busy={total_busy}")), "{log}");
}

#[test]
fn a_soak_of_sustained_load_shows_no_memory_growth() {
    let secs: u64 = std::env::var("LHGD_SOAK_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(120);
    let (_dir, d) = start("soak", &[]);
    let deadline = Instant::now() + Duration::from_secs(secs);
    let mut samples = Vec::new();
    let mut served = 0u64;
    let mut round = 0u64;
    while Instant::now() < deadline {
        let workers: Vec<_> = (0..2)
            .map(|i| {
                let a = args(
                    &d.service,
                    &[
                        "--mode",
                        "mixed",
                        "--requests",
                        "30",
                        "--seed",
                        &(round * 2 + i + 1).to_string(),
                    ],
                );
                std::thread::spawn(move || run_client(Path::new(CLIENT), &a, Duration::from_secs(300)))
            })
            .collect();
        for w in workers {
            let (st, out, err) = w.join().unwrap();
            assert!(st.success(), "{out}\n{err}");
            let s = summary(&out);
            assert_eq!(s["invalid"], 0, "{s}");
            assert_eq!(s["wrong_status"], 0, "{s}");
            served += s["ok"].as_u64().unwrap();
        }
        samples.push(d.rss_kib());
        round += 1;
    }
    assert!(samples.len() >= 3, "soak too short: {samples:?}");
    // No growth trend: the last third's mean stays within 10 % (+16 MiB) of the first third's.
    let third = samples.len() / 3;
    let mean = |s: &[u64]| s.iter().sum::<u64>() as f64 / s.len() as f64;
    let (first, last) = (
        mean(&samples[..third.max(1)]),
        mean(&samples[samples.len() - third.max(1)..]),
    );
    assert!(
        last <= first * 1.1 + 16.0 * 1024.0,
        "RSS grew from {first:.0} to {last:.0} KiB: {samples:?}"
    );
    eprintln!("soak: {secs} s, {served} answers, RSS samples (KiB) {samples:?}");
    stop(d);
}

#[test]
fn the_shared_memory_of_a_daemon_is_owner_only() {
    let (_dir, d) = start("perm", &[]);
    use std::os::unix::fs::PermissionsExt;
    // The daemon's data segments, dynamic configs and event managers; the
    // 16-byte global node counter of iceoryx2 is world-writable by design.
    let mut checked = 0;
    for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("iox2_")
            && (name.ends_with(".data") || name.ends_with(".dynamic") || name.ends_with(".event_mgmt"))
            && let Ok(m) = e.metadata()
        {
            let mode = m.permissions().mode();
            assert_eq!(mode & 0o077, 0, "{name} is {mode:o}");
            checked += 1;
        }
    }
    assert!(checked > 0);
    stop(d);
}
