//! End-to-end latency and throughput of goal-pose queries through real
//! processes: the in-process floor, the iceoryx2 daemon (batching on and
//! off), the IPC-only mode (fixed answers: transport cost alone), the same
//! through `lhgd-gateway` over Zenoh on loopback (its overhead over the local
//! path), and the Unix-socket + bincode 2 baseline, all in one run on one
//! machine.
//!
//! `cargo run --release -p lhgd-benches --bin e2e -- [--requests 200] [--runs 3] [--quick] [--out DIR]`
//!
//! Every configuration is measured `--runs` times (each run a fresh daemon);
//! each measurement starts with `--warmup` requests per client that are not
//! recorded, and records about `--requests` round trips in all (split over
//! the clients). The table gives the median over the runs of each quantile
//! and its spread (min–max over the runs).
//!
//! Two query mixes: the harness's (`mug_query`: whole-surface clouds, the mug
//! named in 3 of 4 queries) and the user's setting (`view`: one camera's
//! view with 1 mm noise and 1 % flying pixels, no mug named — the completed
//! unknown-mug model).
//!
//! Writes `e2e.json` and `e2e.png` into `--out` (default `benches/`) and
//! prints a markdown table. Every loop is bounded; the run stops by itself.

use std::io::{BufRead, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use clap::Parser;

// The in-process floor runs here: the same allocator as the daemon.
#[global_allocator]
static ALLOCATOR: lhgd_daemon::MiMalloc = lhgd_daemon::MiMalloc;
use lhgd_benches::queries::{self, query};
use lhgd_benches::uds::{UdsRequest, UdsResponse, read_frame, write_frame};
use lhgd_client::{Client, ClientConfig, GoalQuery, Instruction, Transport, ZenohEndpoint};
use lhgd_engine::pipeline::Pipeline;
use lhgd_tests::harness::{
    DaemonProcess, free_loopback_locator, start_gateway as start_gateway_process, unique_service,
    write_config,
};
use serde_json::{Value, json};

#[derive(Parser)]
struct Args {
    /// Recorded requests per configuration (over all its clients).
    #[arg(long, default_value_t = 200)]
    requests: usize,
    /// Unrecorded requests per client before the recorded ones.
    #[arg(long, default_value_t = 5)]
    warmup: usize,
    /// Repetitions of the whole set (fresh daemons each time).
    #[arg(long, default_value_t = 3)]
    runs: usize,
    /// IPC-only requests per configuration (they are cheap).
    #[arg(long, default_value_t = 2000)]
    ipc_requests: usize,
    /// A tiny run (2 requests, K ≤ 8, ≤ 2 clients) to check the harness works.
    #[arg(long)]
    quick: bool,
    /// Only the rows of issue #15's batching target: K = 32 from 1, 2, 4 and
    /// 8 clients, batching on and off (a few minutes instead of the whole set).
    #[arg(long)]
    only_batching: bool,
    #[arg(long, default_value = "benches")]
    out: PathBuf,
    // Worker mode (the coordinator re-executes itself with these).
    #[arg(long, hide = true)]
    worker: bool,
    #[arg(long, hide = true, default_value = "iox")]
    transport: String,
    #[arg(long, hide = true, default_value = "")]
    target: String,
    #[arg(long, hide = true, default_value_t = 1024)]
    points: usize,
    #[arg(long, hide = true, default_value_t = 32)]
    k: usize,
    #[arg(long, hide = true, default_value_t = 1)]
    seed: u64,
    #[arg(long, hide = true, default_value = "mix")]
    queries: String,
}

fn unix_ns() -> u64 {
    SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as u64
}

/// Worker: send `requests` queries, report round trips (µs) and the span.
fn worker(a: &Args) {
    let queries: Vec<GoalQuery> = (0..a.requests.min(64))
        .map(|i| query(&a.queries, a.seed * 1000 + i as u64, a.points, a.k))
        .collect();
    let mut rtts = Vec::with_capacity(a.requests);
    let mut errors = 0usize;
    let mut start = unix_ns();
    match a.transport.as_str() {
        "iox" | "zenoh" => {
            let transport = match a.target.split_once('|') {
                // `key|locator`: through a gateway.
                Some((key, locator)) if a.transport == "zenoh" => {
                    Transport::Zenoh(ZenohEndpoint::new(key, locator))
                }
                _ => Transport::Local,
            };
            let client = Client::connect(&ClientConfig {
                service: a.target.clone(),
                timeout: Duration::from_secs(60),
                max_points: a.points,
                transport,
            })
            .expect("connect");
            for i in 0..a.warmup {
                let _ = client.plan(&queries[i % queries.len()]);
            }
            start_barrier();
            start = unix_ns();
            for i in 0..a.requests {
                let t = Instant::now();
                match client.plan(&queries[i % queries.len()]) {
                    Ok(_) => rtts.push(t.elapsed().as_nanos() as u64),
                    Err(_) => errors += 1,
                }
            }
        }
        _ => {
            let mut s = UnixStream::connect(&a.target).expect("connect to the UDS baseline");
            let mut buf = Vec::new();
            start_barrier();
            for i in 0..a.warmup + a.requests {
                let q = &queries[i % queries.len()];
                let Instruction::Text(text) = &q.instruction else {
                    unreachable!()
                };
                let r = UdsRequest {
                    rack: q.rack.clone(),
                    rack_pose: q.rack_pose,
                    mug_pose: q.mug_pose,
                    known_mug: q.known_mug.clone(),
                    instruction: text.clone(),
                    k: q.k as u16,
                    seed: q.seed,
                    cloud: q.cloud.clone(),
                };
                let t = Instant::now();
                write_frame(&mut s, &r).expect("send");
                let resp: UdsResponse = read_frame(&mut s, &mut buf).expect("receive");
                if i < a.warmup {
                    start = unix_ns();
                    continue;
                }
                if resp.status == 0 {
                    rtts.push(t.elapsed().as_nanos() as u64);
                } else {
                    errors += 1;
                }
            }
        }
    }
    println!(
        "{}",
        json!({"rtt_ns": rtts, "errors": errors, "start_ns": start, "end_ns": unix_ns()})
    );
}

/// Say `ready` to the coordinator and wait for its `go`: every client of a
/// row starts recording together, after all of them have built their
/// queries (meshes sampled, views cast — seconds of CPU for 8 clients) and
/// warmed up. Without it the first clients recorded while the others still
/// built theirs on the same two cores, and the multi-client rows measured
/// that contention. A closed stdin (the coordinator gone) also releases it.
fn start_barrier() {
    let mut out = std::io::stdout().lock();
    writeln!(out, "ready").expect("tell the coordinator");
    out.flush().expect("tell the coordinator");
    let mut line = String::new();
    let _ = std::io::stdin().lock().read_line(&mut line);
}

/// Latency summary of one configuration.
#[derive(Debug, Clone)]
struct Row {
    path: String,
    points: usize,
    k: usize,
    clients: usize,
    n: usize,
    errors: usize,
    p50_us: f64,
    p99_us: f64,
    p999_us: f64,
    max_us: f64,
    throughput: f64,
}

fn summarise(
    path: &str,
    points: usize,
    k: usize,
    clients: usize,
    mut ns: Vec<u64>,
    errors: usize,
    span_s: f64,
) -> Row {
    ns.sort_unstable();
    let q = |p: f64| {
        if ns.is_empty() {
            f64::NAN
        } else {
            ns[((ns.len() - 1) as f64 * p).round() as usize] as f64 / 1e3
        }
    };
    Row {
        path: path.into(),
        points,
        k,
        clients,
        n: ns.len(),
        errors,
        p50_us: q(0.5),
        p99_us: q(0.99),
        p999_us: q(0.999),
        max_us: q(1.0),
        throughput: ns.len() as f64 / span_s.max(1e-9),
    }
}

/// What each worker of a configuration sends.
struct Load<'a> {
    mix: &'a str,
    requests: usize,
    warmup: usize,
}

/// One configuration through worker processes, summarised as the row `label`.
fn run_workers(
    label: &str,
    transport: &str,
    target: &str,
    clients: usize,
    load: &Load,
    points: usize,
    k: usize,
) -> Row {
    let exe = std::env::current_exe().unwrap();
    let per_client = load.requests.div_ceil(clients);
    let children: Vec<_> = (0..clients)
        .map(|c| {
            Command::new(&exe)
                .args(["--worker", "--transport", transport, "--target", target])
                .args(["--queries", load.mix, "--warmup", &load.warmup.to_string()])
                .args([
                    "--requests",
                    &per_client.to_string(),
                    "--points",
                    &points.to_string(),
                ])
                .args(["--k", &k.to_string(), "--seed", &(c as u64 + 1).to_string()])
                .stdin(std::process::Stdio::piped())
                .stdout(std::process::Stdio::piped())
                .spawn()
                .expect("spawn worker")
        })
        .collect();
    // The start barrier (`start_barrier`): every worker's `ready`, then `go` to all.
    let mut readers: Vec<_> = children
        .into_iter()
        .map(|mut c| {
            let out = std::io::BufReader::new(c.stdout.take().expect("piped stdout"));
            (c, out)
        })
        .collect();
    for (_, out) in &mut readers {
        let mut line = String::new();
        out.read_line(&mut line).expect("worker stdout");
        assert_eq!(line.trim(), "ready", "a worker ended before its start barrier");
    }
    for (c, _) in &mut readers {
        let stdin = c.stdin.as_mut().expect("piped stdin");
        stdin
            .write_all(b"go\n")
            .and_then(|_| stdin.flush())
            .expect("release a worker");
    }
    let (mut all, mut errors, mut start, mut end) = (Vec::new(), 0usize, u64::MAX, 0u64);
    for (mut c, mut out) in readers {
        let mut rest = Vec::new();
        out.read_to_end(&mut rest).expect("worker stdout");
        let status = c.wait().expect("worker");
        assert!(status.success(), "a worker failed: {status}");
        let v: Value = serde_json::from_slice(&rest).unwrap_or_else(|e| panic!("worker output: {e}"));
        all.extend(
            v["rtt_ns"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_u64().unwrap()),
        );
        errors += v["errors"].as_u64().unwrap() as usize;
        start = start.min(v["start_ns"].as_u64().unwrap());
        end = end.max(v["end_ns"].as_u64().unwrap());
    }
    let span_s = end.saturating_sub(start) as f64 / 1e9;
    summarise(label, points, k, clients, all, errors, span_s)
}

fn bench_daemon() -> PathBuf {
    std::env::current_exe()
        .unwrap()
        .with_file_name("lhgd-bench-daemon")
}

/// An `lhgd-gateway` in front of daemon `d` on a free loopback port;
/// returns it and the worker target `key|locator`.
fn start_gateway(d: &DaemonProcess) -> (DaemonProcess, String) {
    let key = format!("lhgd-bench/{}/goal_pose", d.pid());
    let locator = free_loopback_locator();
    let exe = std::env::current_exe()
        .unwrap()
        .with_file_name("lhgd-bench-gateway");
    let g = start_gateway_process(&exe, &d.service, &key, &locator, &[], Duration::from_secs(60));
    (g, format!("{key}|{locator}"))
}

fn start_daemon(dir: &Path, tag: &str, overrides: &[(&str, &str)], extra: &[&str]) -> DaemonProcess {
    let service = unique_service(tag);
    let config = write_config("rack.toml", dir, &service, overrides);
    DaemonProcess::start(
        &bench_daemon(),
        &config,
        &service,
        extra,
        Duration::from_secs(120),
    )
}

/// The in-process floor: the same queries through `Pipeline::plan` here.
fn in_process(p: &Pipeline, load: &Load, points: usize, k: usize) -> Row {
    let mut ns = Vec::new();
    let mut t0 = Instant::now();
    for i in 0..load.warmup + load.requests {
        if i == load.warmup {
            ns.clear();
            t0 = Instant::now();
        }
        let q = query(load.mix, 1000 + (i % 64) as u64, points, k);
        let eq = queries::in_process(q);
        let t = Instant::now();
        let r = p.plan(std::slice::from_ref(&eq));
        ns.push(t.elapsed().as_nanos() as u64);
        assert!(r[0].is_ok(), "{:?}", r[0]);
    }
    let path = if load.mix == "view" {
        "in-process, one view, unknown mug"
    } else {
        "in-process"
    };
    summarise(path, points, k, 1, ns, 0, t0.elapsed().as_secs_f64())
}

fn table(rows: &[(Row, [(f64, f64); 3])]) -> String {
    let mut s = String::from(
        "| path | points | K | clients | n | errors | p50 ms [runs] | p99 ms [runs] | p99.9 ms | max ms | req/s [runs] |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for (r, [p50, p99, rps]) in rows {
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {:.3} [{:.3}–{:.3}] | {:.3} [{:.3}–{:.3}] | {:.3} | {:.3} | {:.1} [{:.1}–{:.1}] |\n",
            r.path,
            r.points,
            r.k,
            r.clients,
            r.n,
            r.errors,
            r.p50_us / 1e3,
            p50.0 / 1e3,
            p50.1 / 1e3,
            r.p99_us / 1e3,
            p99.0 / 1e3,
            p99.1 / 1e3,
            r.p999_us / 1e3,
            r.max_us / 1e3,
            r.throughput,
            rps.0,
            rps.1
        );
    }
    s
}

fn plot(rows: &[Row], path: &Path) {
    use lhgd::plot::{Chart, Series};
    let pick = |name: &str, f: &dyn Fn(&Row) -> Option<f64>| Series {
        name: name.into(),
        colour: match name.len() % 3 {
            0 => [200, 60, 40],
            1 => [40, 90, 200],
            _ => [40, 150, 60],
        },
        points: rows
            .iter()
            .filter_map(|r| f(r).map(|x| (x, r.p50_us / 1e3)))
            .collect(),
    };
    let by_k = Chart {
        title: "p50 latency vs K (1 client, 1024 points, T=50)".into(),
        x_label: "K".into(),
        y_label: "ms".into(),
        log_y: false,
        series: vec![
            pick("iceoryx2 daemon", &|r| {
                (r.path == "iceoryx2" && r.clients == 1 && r.points == 1024).then_some(r.k as f64)
            }),
            pick("in-process", &|r| {
                (r.path == "in-process" && r.points == 1024).then_some(r.k as f64)
            }),
        ],
    };
    let by_clients = Chart {
        title: "p50 latency vs clients (K=32, 1024 points)".into(),
        x_label: "clients".into(),
        y_label: "ms".into(),
        log_y: false,
        series: vec![pick("iceoryx2, batching on", &|r| {
            (r.path == "iceoryx2" && r.k == 32 && r.points == 1024).then_some(r.clients as f64)
        })],
    };
    let render = |c: &Chart| {
        c.render(640, 360)
            .unwrap_or_else(|e| panic!("rendering {}: {e:#}", c.title))
    };
    let (a, b) = (render(&by_k), render(&by_clients));
    let mut img = image::RgbImage::new(1280, 360);
    image::imageops::replace(&mut img, &a, 0, 0);
    image::imageops::replace(&mut img, &b, 640, 0);
    img.save(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

/// CPU used by process `pid` over `window` (percent of one core), from
/// `/proc/<pid>/stat` (utime + stime, in clock ticks of 1/100 s on Linux).
fn idle_cpu_percent(pid: u32, window: Duration) -> f64 {
    let pid = pid.to_string();
    let ticks = || lhgd_benches::cpu_seconds(&pid);
    let (t0, c0) = (Instant::now(), ticks());
    std::thread::sleep(window);
    let (c1, dt) = (ticks(), t0.elapsed().as_secs_f64());
    (c1 - c0) / dt * 100.0
}

/// Points of the large-cloud rows (smaller under `--quick`).
fn big_cloud(quick: bool) -> usize {
    if quick { 2048 } else { 16384 }
}

/// One run of the batching rows only (`--only-batching`): K = 32, the
/// harness mix, each client count with batching on and then off.
fn run_batching(dir: &Path, requests: usize, warmup: usize, quick: bool) -> (Vec<Row>, (f64, f64)) {
    let clients: &[usize] = if quick { &[1, 2] } else { &[1, 2, 4, 8] };
    let k = if quick { 8 } else { 32 };
    let mix = Load {
        mix: "mix",
        requests,
        warmup,
    };
    let mut rows = Vec::new();
    let started = Instant::now();
    let mut d = start_daemon(dir, "e2e", &[], &[]);
    let ready_s = started.elapsed().as_secs_f64();
    let idle = idle_cpu_percent(d.pid(), Duration::from_secs(3));
    for &c in clients {
        rows.push(run_workers("iceoryx2", "iox", &d.service, c, &mix, 1024, k));
    }
    d.signal("TERM");
    d.wait_exit(Duration::from_secs(60));
    rows.extend(batching_off(dir, clients, &mix, k));
    (rows, (ready_s, idle))
}

/// The rows of a daemon with batching off (`max_batch = 1`), one per client count.
fn batching_off(dir: &Path, clients: &[usize], load: &Load, k: usize) -> Vec<Row> {
    let mut d = start_daemon(dir, "e2e-nobatch", &[("max_batch = 8", "max_batch = 1")], &[]);
    let rows = clients
        .iter()
        .map(|&c| run_workers("iceoryx2, batching off", "iox", &d.service, c, load, 1024, k))
        .collect();
    d.signal("TERM");
    d.wait_exit(Duration::from_secs(60));
    rows
}

/// One run of every configuration.
/// Returns the rows, and the daemon's start-to-ready time (s) and idle CPU (%).
fn run_once(
    dir: &Path,
    requests: usize,
    ipc_requests: usize,
    warmup: usize,
    quick: bool,
) -> (Vec<Row>, (f64, f64)) {
    let ks: &[usize] = if quick { &[1, 8] } else { &[1, 8, 32] };
    let clients: &[usize] = if quick { &[1, 2] } else { &[1, 2, 4, 8] };
    let big = big_cloud(quick);
    let k_main = *ks.last().unwrap();
    let mix = Load {
        mix: "mix",
        requests,
        warmup,
    };
    let view = Load { mix: "view", ..mix };
    let ipc = Load {
        requests: ipc_requests,
        ..mix
    };
    let mut rows = Vec::new();

    eprintln!("in-process floor …");
    let cfg_path = write_config("rack.toml", dir, "lhgd-bench/inproc", &[]);
    let checked = lhgd_daemon::config::Config::read(&cfg_path)
        .and_then(|c| c.check(&cfg_path))
        .expect("configs/rack.toml loads");
    for &k in ks {
        rows.push(in_process(&checked.pipeline, &mix, 1024, k));
    }
    rows.push(in_process(&checked.pipeline, &mix, big, k_main));
    rows.push(in_process(&checked.pipeline, &view, 1024, k_main));
    drop(checked);

    eprintln!("iceoryx2 daemon, batching on …");
    let started = Instant::now();
    let mut d = start_daemon(dir, "e2e", &[], &[]);
    let ready_s = started.elapsed().as_secs_f64();
    let idle = idle_cpu_percent(d.pid(), Duration::from_secs(3));
    for &k in ks {
        rows.push(run_workers("iceoryx2", "iox", &d.service, 1, &mix, 1024, k));
    }
    rows.push(run_workers("iceoryx2", "iox", &d.service, 1, &mix, big, k_main));
    rows.push(run_workers(
        "iceoryx2, one view, unknown mug",
        "iox",
        &d.service,
        1,
        &view,
        1024,
        k_main,
    ));
    for &c in &clients[1..] {
        rows.push(run_workers("iceoryx2", "iox", &d.service, c, &mix, 1024, k_main));
    }
    let (mut g, target) = start_gateway(&d);
    rows.push(run_workers(
        "Zenoh via lhgd-gateway",
        "zenoh",
        &target,
        1,
        &mix,
        1024,
        k_main,
    ));
    g.signal("TERM");
    g.wait_exit(Duration::from_secs(30));
    d.signal("TERM");
    d.wait_exit(Duration::from_secs(60));

    eprintln!("iceoryx2 daemon, batching off …");
    rows.extend(batching_off(dir, &clients[1..], &mix, k_main));

    // The fast mode (`diffusion.steps`, never the default): the same
    // requests with the reverse diffusion respaced to fewer steps.
    for steps in [25, 10] {
        eprintln!("iceoryx2 daemon, T = {steps} …");
        let to = format!("steps = {steps}");
        let mut d = start_daemon(dir, "e2e-fast", &[("steps = 50", to.as_str())], &[]);
        for (label, load) in [
            (format!("iceoryx2, T = {steps}"), &mix),
            (format!("iceoryx2, T = {steps}, one view, unknown mug"), &view),
        ] {
            rows.push(run_workers(&label, "iox", &d.service, 1, load, 1024, k_main));
        }
        d.signal("TERM");
        d.wait_exit(Duration::from_secs(60));
    }

    eprintln!("IPC-only (fixed answers) …");
    let mut d = start_daemon(dir, "e2e-ipc", &[], &["--ipc-only"]);
    for pts in [1024, big] {
        rows.push(run_workers(
            "iceoryx2 IPC-only",
            "iox",
            &d.service,
            1,
            &ipc,
            pts,
            k_main,
        ));
    }
    // The same fixed answers through the gateway: what Zenoh adds.
    let (mut g, target) = start_gateway(&d);
    for pts in [1024, big] {
        rows.push(run_workers(
            "Zenoh IPC-only",
            "zenoh",
            &target,
            1,
            &ipc,
            pts,
            k_main,
        ));
    }
    g.signal("TERM");
    g.wait_exit(Duration::from_secs(30));
    d.signal("TERM");
    d.wait_exit(Duration::from_secs(60));

    eprintln!("UDS + bincode baseline …");
    for (ipc_only, label) in [(true, "UDS+bincode IPC-only"), (false, "UDS+bincode")] {
        let sock = dir.join(format!("uds-{ipc_only}.sock"));
        let sock_s = sock.display().to_string();
        let mut extra = vec!["--uds", sock_s.as_str()];
        if ipc_only {
            extra.push("--ipc-only");
        }
        let d = start_daemon(dir, "e2e-uds", &[], &extra);
        let sizes: Vec<usize> = if ipc_only { vec![1024, big] } else { vec![1024] };
        for pts in sizes {
            let load = if ipc_only { &ipc } else { &mix };
            rows.push(run_workers(label, "uds", &sock_s, 1, load, pts, k_main));
        }
        drop(d);
    }
    (rows, (ready_s, idle))
}

/// Median of the runs' values (the upper one for an even count), and their min–max.
fn spread(v: &[f64]) -> (f64, f64, f64) {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[0], v[v.len() - 1])
}

/// One row per configuration: each quantile's median over the runs; n and
/// errors summed.
fn combine(runs: &[Vec<Row>]) -> Vec<(Row, [(f64, f64); 3])> {
    (0..runs[0].len())
        .map(|i| {
            let all: Vec<&Row> = runs.iter().map(|r| &r[i]).collect();
            let pick = |f: &dyn Fn(&Row) -> f64| spread(&all.iter().map(|r| f(r)).collect::<Vec<_>>());
            let (p50, p50_lo, p50_hi) = pick(&|r| r.p50_us);
            let (p99, p99_lo, p99_hi) = pick(&|r| r.p99_us);
            let (rps, rps_lo, rps_hi) = pick(&|r| r.throughput);
            let row = Row {
                n: all.iter().map(|r| r.n).sum(),
                errors: all.iter().map(|r| r.errors).sum(),
                p50_us: p50,
                p99_us: p99,
                p999_us: pick(&|r| r.p999_us).0,
                max_us: all.iter().map(|r| r.max_us).fold(0.0, f64::max),
                throughput: rps,
                ..all[0].clone()
            };
            (row, [(p50_lo, p50_hi), (p99_lo, p99_hi), (rps_lo, rps_hi)])
        })
        .collect()
}

fn main() {
    let a = Args::parse();
    if a.worker {
        worker(&a);
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (requests, ipc_requests, runs) = if a.quick {
        (2, 50, 1)
    } else {
        (a.requests, a.ipc_requests, a.runs.max(1))
    };
    let t0 = Instant::now();
    let (all_runs, daemon): (Vec<Vec<Row>>, Vec<(f64, f64)>) = (0..runs)
        .map(|r| {
            eprintln!("run {} of {runs}", r + 1);
            if a.only_batching {
                run_batching(dir.path(), requests, a.warmup, a.quick)
            } else {
                run_once(dir.path(), requests, ipc_requests, a.warmup, a.quick)
            }
        })
        .unzip();
    let combined = combine(&all_runs);
    let rows: Vec<Row> = combined.iter().map(|(r, _)| r.clone()).collect();

    let elapsed = t0.elapsed().as_secs_f64();
    let md = table(&combined);
    println!("{md}");
    let ready: Vec<f64> = daemon.iter().map(|d| d.0).collect();
    let idle: Vec<f64> = daemon.iter().map(|d| d.1).collect();
    println!(
        "Daemon start to `ready`: {:.2} s [{:.2}–{:.2}]; idle daemon CPU over 3 s: {:.2} % [{:.2}–{:.2}] of one core.",
        spread(&ready).0,
        spread(&ready).1,
        spread(&ready).2,
        spread(&idle).0,
        spread(&idle).1,
        spread(&idle).2
    );
    // What Zenoh adds to a request: the same fixed answers both ways.
    let p50 = |path: &str, pts: usize| {
        rows.iter()
            .find(|r| r.path == path && r.points == pts)
            .map_or(f64::NAN, |r| r.p50_us)
    };
    let big = big_cloud(a.quick);
    let overhead: Vec<(usize, f64)> = [1024, big]
        .iter()
        .map(|&pts| {
            let (z, l) = (p50("Zenoh IPC-only", pts), p50("iceoryx2 IPC-only", pts));
            println!(
                "Zenoh overhead over the local path, {pts} points: p50 {:.3} ms ({:.3} − {:.3} ms).",
                (z - l) / 1e3,
                z / 1e3,
                l / 1e3
            );
            (pts, z - l)
        })
        .collect();
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_default();
    let json_rows: Vec<Value> = rows
        .iter()
        .map(|r| {
            json!({"path": r.path, "points": r.points, "k": r.k, "clients": r.clients, "n": r.n, "errors": r.errors,
                   "p50_us": r.p50_us, "p99_us": r.p99_us, "p999_us": r.p999_us, "max_us": r.max_us, "throughput_rps": r.throughput})
        })
        .collect();
    std::fs::create_dir_all(&a.out).unwrap();
    let report = json!({
        "machine": {"cpu": cpu, "cores": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0)},
        "requests_per_row": requests, "ipc_requests": ipc_requests, "warmup_per_client": a.warmup, "runs": runs,
        "daemon_start_to_ready_s": ready, "daemon_idle_cpu_percent": idle,
        "elapsed_s": elapsed, "rows": json_rows,
        "zenoh_overhead_p50_us": overhead.iter().map(|(pts, d)| json!({"points": pts, "overhead_us": d})).collect::<Vec<_>>(),
        "per_run": all_runs.iter().map(|run| run.iter().map(|r| json!({"path": r.path, "points": r.points, "k": r.k,
            "clients": r.clients, "p50_us": r.p50_us, "p99_us": r.p99_us, "p999_us": r.p999_us, "throughput_rps": r.throughput})).collect::<Vec<_>>()).collect::<Vec<_>>(),
    });
    std::fs::write(
        a.out.join("e2e.json"),
        serde_json::to_string_pretty(&report).unwrap(),
    )
    .unwrap();
    plot(&rows, &a.out.join("e2e.png"));
    eprintln!("wrote {}/e2e.json and e2e.png in {elapsed:.0} s", a.out.display());
}
