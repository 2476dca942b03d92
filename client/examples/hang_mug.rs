//! A controller loop asking `lhgd-daemon` where to hang a mug.
//!
//! Start the daemon first (`cargo run --release -p lhgd-daemon -- --config configs/rack.toml`),
//! then: `cargo run --release -p lhgd-client --example hang_mug -- --cycles 5`
//!
//! Each cycle "observes" a shipped mug (its OBJ surface sampled at a pose
//! that drifts from cycle to cycle, as a tracked object would), writes the
//! cloud straight into the daemon's shared memory (the zero-copy loan), and
//! prints the ranked goal poses with the daemon's per-stage timings.
//!
//! Options: --service S --rack R --mug ID --instruction "…" --cycles N --points N --k K --hz F
//!
//! Over Zenoh, to a daemon on another host through its `lhgd-gateway`
//! (README "Serving other hosts"), the same loop unchanged:
//! `cargo run --release -p lhgd-client --features zenoh --example hang_mug -- --zenoh tcp/10.0.0.5:7447 --key lhgd/planner-1/goal_pose`

use std::path::PathBuf;
use std::time::{Duration, Instant};

use lhgd_client::{Client, ClientConfig, ClientError, GoalQuery, Point};

struct Args {
    service: String,
    rack: String,
    mug: String,
    instruction: String,
    cycles: usize,
    points: usize,
    k: usize,
    hz: f64,
    /// A gateway's Zenoh locator; unset = iceoryx2 on this host.
    zenoh: Option<String>,
    key: String,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        service: lhgd_shared::DEFAULT_SERVICE.into(),
        rack: "rack_height".into(),
        mug: "mug_unseen_000".into(),
        instruction: "place the mug on the higher rack".into(),
        cycles: 3,
        points: 1024,
        k: 8,
        hz: 5.0,
        zenoh: None,
        key: "lhgd/goal_pose".into(),
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--service" => a.service = value()?,
            "--rack" => a.rack = value()?,
            "--mug" => a.mug = value()?,
            "--instruction" => a.instruction = value()?,
            "--cycles" => a.cycles = value()?.parse().map_err(|e| format!("--cycles: {e}"))?,
            "--points" => a.points = value()?.parse().map_err(|e| format!("--points: {e}"))?,
            "--k" => a.k = value()?.parse().map_err(|e| format!("--k: {e}"))?,
            "--hz" => a.hz = value()?.parse().map_err(|e| format!("--hz: {e}"))?,
            "--zenoh" => a.zenoh = Some(value()?),
            "--key" => a.key = value()?,
            "-h" | "--help" => {
                return Err(
                    "options: --service --rack --mug --instruction --cycles --points --k --hz --zenoh LOCATOR --key KEY".into(),
                );
            }
            other => return Err(format!("unknown option {other}")),
        }
    }
    Ok(a)
}

/// The mug's surface in its own frame: triangles of the shipped OBJ.
fn load_mesh(id: &str) -> Result<Vec<[Point; 3]>, String> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../assets/mugs/{id}.obj"));
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut v: Vec<Point> = Vec::new();
    let mut tris = Vec::new();
    for line in text.lines() {
        let mut f = line.split_whitespace();
        match f.next() {
            Some("v") => {
                let c: Vec<f32> = f.take(3).filter_map(|s| s.parse().ok()).collect();
                v.push([c[0], c[1], c[2]]);
            }
            Some("f") => {
                let idx: Vec<usize> = f
                    .filter_map(|s| s.split('/').next()?.parse::<usize>().ok())
                    .collect();
                for w in 1..idx.len().saturating_sub(1) {
                    tris.push([v[idx[0] - 1], v[idx[w] - 1], v[idx[w + 1] - 1]]);
                }
            }
            _ => {}
        }
    }
    if tris.is_empty() {
        return Err(format!("{}: no faces", path.display()));
    }
    Ok(tris)
}

/// Area-weighted surface samples (a fixed-seed xorshift: the run is reproducible).
fn sample_surface(tris: &[[Point; 3]], n: usize, seed: u64, out: &mut [Point], pose: &Pose2) {
    let area = |t: &[Point; 3]| {
        let (a, b, c) = (t[0], t[1], t[2]);
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let x = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        0.5 * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
    };
    let mut cdf = Vec::with_capacity(tris.len());
    let mut total = 0.0;
    for t in tris {
        total += area(t);
        cdf.push(total);
    }
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut rand = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    for p in out.iter_mut().take(n) {
        let r = rand() * total;
        let t = &tris[cdf.partition_point(|&c| c < r).min(tris.len() - 1)];
        let (mut a, mut b) = (rand(), rand());
        if a + b > 1.0 {
            (a, b) = (1.0 - a, 1.0 - b);
        }
        let local: Point =
            std::array::from_fn(|i| t[0][i] + a * (t[1][i] - t[0][i]) + b * (t[2][i] - t[0][i]));
        *p = pose.apply(local);
    }
}

/// A planar pose: yaw about world z plus a translation (how a mug stands on a table).
struct Pose2 {
    yaw: f32,
    at: Point,
}

impl Pose2 {
    fn apply(&self, p: Point) -> Point {
        let (s, c) = self.yaw.sin_cos();
        [
            c * p[0] - s * p[1] + self.at[0],
            s * p[0] + c * p[1] + self.at[1],
            p[2] + self.at[2],
        ]
    }

    fn wire(&self) -> [f32; 7] {
        let (s, c) = (self.yaw / 2.0).sin_cos();
        [self.at[0], self.at[1], self.at[2], c, 0.0, 0.0, s]
    }
}

/// iceoryx2 unless `--zenoh` names a gateway.
fn transport(args: &Args) -> Result<lhgd_client::Transport, String> {
    match &args.zenoh {
        None => Ok(lhgd_client::Transport::Local),
        #[cfg(feature = "zenoh")]
        Some(locator) => Ok(lhgd_client::Transport::Zenoh(lhgd_client::ZenohEndpoint::new(
            &args.key, locator,
        ))),
        #[cfg(not(feature = "zenoh"))]
        Some(_) => Err(format!(
            "--zenoh {} needs the client built with `--features zenoh` (key {})",
            args.zenoh.as_deref().unwrap_or(""),
            args.key
        )),
    }
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("hang_mug: {e}");
            std::process::exit(2);
        }
    };
    let tris = load_mesh(&args.mug).unwrap_or_else(|e| {
        eprintln!("hang_mug: {e}");
        std::process::exit(2)
    });
    let config = ClientConfig {
        service: args.service.clone(),
        timeout: Duration::from_secs(5),
        max_points: args.points,
        transport: transport(&args).unwrap_or_else(|e| {
            eprintln!("hang_mug: {e}");
            std::process::exit(2)
        }),
    };
    let client = match Client::connect(&config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("hang_mug: {e}");
            std::process::exit(1);
        }
    };
    let period = Duration::from_secs_f64(1.0 / args.hz.max(0.01));
    for cycle in 0..args.cycles {
        let tick = Instant::now();
        // The tracked mug drifts a little between cycles.
        let mug = Pose2 {
            yaw: 0.3 * cycle as f32,
            at: [0.30 + 0.01 * cycle as f32, -0.15, 0.0],
        };
        let query = GoalQuery {
            rack_pose: [0.55, 0.05, 0.0, 1.0, 0.0, 0.0, 0.0],
            mug_pose: Some(mug.wire()),
            known_mug: Some(args.mug.clone()),
            k: args.k,
            seed: cycle as u64,
            ..GoalQuery::new(&args.rack, &args.instruction, vec![])
        };
        // Zero-copy locally: the cloud is written into the daemon's shared memory
        // (over Zenoh the loan is a heap buffer sent as the query's payload).
        let answer = client.loan(args.points).and_then(|mut loan| {
            sample_surface(&tris, args.points, cycle as u64 + 1, loan.points_mut(), &mug);
            client.send_loan(loan, &query)
        });
        match answer {
            Ok(a) => {
                let t = a.timings;
                println!(
                    "cycle {cycle}: {} candidates, hook {}, round trip {:.1} ms (queue {} µs, encode {} µs, diffusion {} µs, GDC {} µs, batch of {})",
                    a.candidates.len(),
                    a.hook.as_ref().map_or("any", |h| h.1.as_str()),
                    a.round_trip_us as f64 / 1e3,
                    t.queue_us,
                    t.encode_us,
                    t.diffusion_us,
                    t.gdc_us,
                    t.batch_size
                );
                if !a.handle_seen {
                    println!(
                        "  the cloud shows no handle: the goals may miss it; send a view that shows the handle"
                    );
                }
                for (rank, c) in a.candidates.iter().take(3).enumerate() {
                    let g = c.goal;
                    println!(
                        "  #{rank}: goal xyz [{:.3}, {:.3}, {:.3}] m, q [{:.3}, {:.3}, {:.3}, {:.3}], C_GDC {:.3}, {}, {} GDC iterations",
                        g[0],
                        g[1],
                        g[2],
                        g[3],
                        g[4],
                        g[5],
                        g[6],
                        c.c_gdc,
                        if c.overlap { "OVERLAPS" } else { "collision-free" },
                        c.iterations
                    );
                }
            }
            Err(e @ ClientError::Rejected { .. }) => {
                eprintln!("cycle {cycle}: {e}");
                std::process::exit(1);
            }
            Err(e) => eprintln!("cycle {cycle}: {e} (transient: {})", e.is_transient()),
        }
        std::thread::sleep(period.saturating_sub(tick.elapsed()));
    }
}
