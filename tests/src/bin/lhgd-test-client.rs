//! A client process for the integration tests: sends a bounded number of
//! requests and prints one JSON summary line on stdout.
//!
//! Modes: `valid` (every answer must be valid), `mixed` (every `--bad-every`th
//! request is malformed on the wire and must be rejected with its status),
//! `send-and-hang` (sends one request, then sleeps until killed: a client
//! that dies mid-request).

use std::collections::BTreeMap;
use std::time::Duration;

use clap::{Parser, ValueEnum};
use lhgd_client::{Client, ClientConfig, ClientError, GoalAnswer, GoalQuery, Status};
use lhgd_tests::clients::{Malformation, check_answer, mug_query};

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Mode {
    Valid,
    Mixed,
    SendAndHang,
}

#[derive(Parser)]
struct Args {
    #[arg(long)]
    service: String,
    #[arg(long, value_enum, default_value = "valid")]
    mode: Mode,
    #[arg(long, default_value_t = 10)]
    requests: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long, default_value_t = 512)]
    points: usize,
    #[arg(long, default_value_t = 4)]
    k: usize,
    #[arg(long, default_value_t = 3)]
    bad_every: usize,
    /// Mixed mode: only every Nth request is valid, the rest malformed (overrides --bad-every).
    #[arg(long, default_value_t = 0)]
    valid_every: usize,
    #[arg(long, default_value_t = 20_000)]
    timeout_ms: u64,
    /// Retry `Busy` answers (after a short pause) instead of counting them.
    #[arg(long)]
    retry_busy: bool,
}

fn main() {
    let a = Args::parse();
    let config = ClientConfig {
        service: a.service.clone(),
        timeout: Duration::from_millis(a.timeout_ms),
        max_points: a.points.max(2048),
        ..ClientConfig::default()
    };
    let client = match Client::connect(&config) {
        Ok(c) => c,
        Err(e) => {
            println!("{}", serde_json::json!({"connect_error": e.to_string()}));
            std::process::exit(2);
        }
    };
    let mut ok = 0usize;
    let mut invalid: Vec<String> = Vec::new();
    let mut statuses: BTreeMap<String, usize> = BTreeMap::new();
    let mut wrong_status = 0usize;
    let mut rtts: Vec<u64> = Vec::new();
    // At most 32 distinct queries: building one samples a mesh.
    let queries: Vec<GoalQuery> = (0..a.requests.clamp(1, 32))
        .map(|i| mug_query(a.seed * 1000 + i as u64, a.points, a.k))
        .collect();
    for i in 0..a.requests {
        let q: GoalQuery = queries[i % queries.len()].clone();
        if a.mode == Mode::SendAndHang {
            let _inflight = client.submit(&q).expect("send");
            // Tells the test the request is out: it kills us now.
            println!("sent");
            std::io::Write::flush(&mut std::io::stdout()).expect("stdout");
            std::thread::sleep(Duration::from_secs(3600));
        }
        let is_bad = a.mode == Mode::Mixed
            && if a.valid_every > 0 {
                i % a.valid_every != 0
            } else {
                i % a.bad_every == a.bad_every - 1
            };
        let bad = is_bad.then(|| Malformation::ALL[i % Malformation::ALL.len()]);
        let answer: Result<GoalAnswer, ClientError> = loop {
            let r = match bad {
                Some(m) => {
                    let (h, cloud) = m.apply(&q, i as u64);
                    client
                        .send_header(h, &cloud)
                        .map(|resp| Outcome::Raw(Box::new(resp), m))
                }
                None => client.plan(&q).map(Outcome::Answer),
            };
            match r {
                Err(ClientError::Busy { .. }) if a.retry_busy => {
                    std::thread::sleep(Duration::from_millis(5));
                    continue;
                }
                Err(e) => break Err(e),
                Ok(Outcome::Answer(ans)) => break Ok(ans),
                Ok(Outcome::Raw(resp, m)) => {
                    let got = resp.status();
                    *statuses
                        .entry(got.map_or("unknown".into(), |s| s.name().to_string()))
                        .or_default() += 1;
                    if got != Some(m.expected()) {
                        wrong_status += 1;
                        invalid.push(format!(
                            "{m:?}: expected {:?}, got {got:?} ({})",
                            m.expected(),
                            resp.message()
                        ));
                    }
                    break Err(ClientError::Rejected {
                        request_id: resp.request_id,
                        status: got.unwrap_or(Status::Internal),
                        message: RAW_MARK.into(),
                    });
                }
            }
        };
        if let Some(m) = bad {
            // A raw answer was counted above; anything else (timeout, transport) is a defect.
            match &answer {
                Err(ClientError::Rejected { message, .. }) if message == RAW_MARK => {}
                other => {
                    wrong_status += 1;
                    invalid.push(format!("{m:?}: no status answer: {other:?}"));
                }
            }
            continue;
        }
        match answer {
            Ok(ans) => match check_answer(&ans, &q) {
                Ok(()) => {
                    ok += 1;
                    rtts.push(ans.round_trip_us);
                }
                Err(why) => invalid.push(why),
            },
            Err(e) => {
                *statuses.entry(status_key(&e)).or_default() += 1;
                invalid.push(e.to_string());
            }
        }
    }
    rtts.sort_unstable();
    let pct = |p: f64| {
        rtts.get(((rtts.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or(0)
    };
    println!(
        "{}",
        serde_json::json!({
            "sent": a.requests,
            "ok": ok,
            "invalid": invalid.len(),
            "invalid_examples": invalid.iter().take(5).collect::<Vec<_>>(),
            "wrong_status": wrong_status,
            "statuses": statuses,
            "rtt_p50_us": pct(0.5),
            "rtt_max_us": rtts.last().copied().unwrap_or(0),
        })
    );
}

/// Marks the synthetic error that carries a raw answer's status.
const RAW_MARK: &str = "raw answer";

enum Outcome {
    Answer(GoalAnswer),
    Raw(Box<lhgd_shared::wire::GoalResponse>, Malformation),
}

fn status_key(e: &ClientError) -> String {
    match e {
        ClientError::Rejected { status, .. } => status.name().to_string(),
        ClientError::Busy { .. } => "Busy".into(),
        ClientError::Timeout { .. } => "Timeout".into(),
        ClientError::DaemonGone { .. } => "DaemonGone".into(),
        other => format!("{other:?}").chars().take(40).collect(),
    }
}
