//! Where the user's setting loses its trials — a diagnostic, not a report.
//!
//! Runs the primary setting of `lhgd eval` (unknown mug, one camera view with
//! 1 mm noise, pose given, K = 8) on held-out mugs, repeats each trial with
//! the mug's exact mesh, and sorts the failures by what went wrong: no hook
//! through the handle, or the hook through it but the rack sunk into the true
//! mug (in the handle tube or the body, and whether the completed model had
//! material there). It counts the network's raw samples (no GDC) that
//! thread the true loop, for the trials no answer threaded. It also measures the completed model's threading test
//! (`CompletedMug::threaded_by`) against the true handle loop, and splits the
//! success by the handle's free play around the rod.
//!
//! ```text
//! cargo run --release -p lhgd --example failures -- --racks family --trials 1
//! ```
//!
//! Its seeds are its own, not `lhgd eval`'s: numbers from it are a probe.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result};
use burn::prelude::Device;
use clap::{Parser, ValueEnum};
use lhgd::cmd::eval::EVAL_PLACEMENT;
use lhgd::dataset::samples::{CloudOptions, RandomScene};
use lhgd::judge::{MeshSolid, handle_seen, penetration};
use lhgd_engine::completion::CompletedMug;
use lhgd_engine::estimate::estimate_mug_pose;
use lhgd_engine::geometry::{Pose, Real, Vec3, compose, geodesic_deg};
use lhgd_engine::language::{RackFacts, ground};
use lhgd_engine::pipeline::{GoalQuery, Instruction, Pipeline, PipelineConfig};
use lhgd_engine::scene::mug::MugSplit;
use lhgd_engine::scene::rack::Section;
use lhgd_engine::scene::rack_family::RackSplit;
use lhgd_engine::scene::success::{OVERLAP_TOL, hook_through_handle};
use lhgd_engine::scene::{AssetLibrary, Mug, Rack};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Racks {
    /// The paper's five racks, with the rack-specific model (`lhgd/`).
    Paper,
    /// The rack family's unseen racks, with the rack-general model (`lhgd_racks/`).
    Family,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Split {
    /// Training mugs: where a choice of the method is calibrated.
    Train,
    Unseen,
    OutOfFamily,
}

#[derive(Parser, Debug)]
struct Args {
    #[arg(long, value_enum, default_value = "paper")]
    racks: Racks,
    #[arg(long, value_enum, default_value = "unseen")]
    split: Split,
    /// Trials per (mug, rack, hook).
    #[arg(long, default_value_t = 2)]
    trials: u64,
    /// Mugs of the split, at most.
    #[arg(long, default_value_t = 24)]
    mugs: usize,
    #[arg(long, default_value = "assets")]
    assets: PathBuf,
    #[arg(long, default_value = "assets/weights")]
    models: PathBuf,
    /// Run only the trials whose view hides the handle (the same trials, and
    /// seeds, as a full run's "handle hidden" block).
    #[arg(long)]
    hidden_only: bool,
    /// Withhold the mug's pose: the pipeline estimates it from the cloud
    /// (`engine::estimate`), and the report splits the trials by how far
    /// the estimate was off.
    #[arg(long)]
    estimate: bool,
    /// Give the mug's pose turned about its body axis by this many degrees
    /// (either way, at random): a frame whose handle direction is off.
    #[arg(long, default_value_t = 0.0)]
    yaw_off_deg: Real,
}

/// One trial's outcome, unknown mug and exact mesh.
#[derive(Debug, Default, Clone)]
struct Row {
    /// The cloud shows the handle (`judge::handle_seen`).
    seen: bool,
    ok_unknown: bool,
    ok_known: bool,
    /// The unknown mug's top answer threads the named hook.
    threads: bool,
    /// Where the deepest rack point inside the true mug lies, and the
    /// completed model's depth there (≤ 0: it called the point free).
    deep_in_handle: bool,
    model_depth: Real,
    /// Per candidate of the unknown-mug answer: truly threaded and free.
    candidates: Vec<(bool, bool)>,
    /// Per candidate: what the completed model says of its threading.
    model_threads: Vec<Option<bool>>,
    /// The handle opening's clearance less the rod's half-thickness (m).
    play: Option<Real>,
    /// The completed model's clearance at the true opening's centre less the true one (m).
    clearance_error: Option<Real>,
    /// Per raw sample (no GDC): truly threaded, and what the completed model says.
    raw: Vec<(bool, Option<bool>)>,
    /// With `--estimate`: the estimate's rotation error (°) and origin error
    /// (m), `None` when the pipeline refused to estimate.
    pose_error: Option<(Real, Real)>,
    /// With `--estimate`: the pipeline refused the request.
    refused: bool,
    /// How far the completed model's +x (the handle's direction it uses)
    /// turns from the given frame's, about the body axis (°).
    frame_yaw_deg: Option<Real>,
    /// How long completing the view took (ms; `CompletedMug::from_cloud`).
    completion_ms: f64,
    /// How long estimating the mug's frame took (ms; with `--estimate`).
    estimate_ms: Option<f64>,
}

fn main() -> Result<()> {
    let a = Args::parse();
    let (weights, rack_ids) = match a.racks {
        Racks::Paper => (a.models.join("lhgd"), None),
        Racks::Family => {
            let lib = AssetLibrary::load(&a.assets).context("loading the assets")?;
            let racks = lib.load_family(&[RackSplit::Unseen])?;
            (
                a.models.join("lhgd_racks"),
                Some(racks.iter().map(|r| r.meta.id.clone()).collect()),
            )
        }
    };
    let mut cfg = PipelineConfig::defaults(a.assets.clone(), weights.clone());
    if let Some(ids) = rack_ids {
        cfg.racks = ids;
    }
    let p = Pipeline::load(cfg, &Device::flex()).with_context(|| format!("loading {}", weights.display()))?;
    let split = match a.split {
        Split::Train => MugSplit::Train,
        Split::Unseen => MugSplit::Unseen,
        Split::OutOfFamily => MugSplit::OutOfFamily,
    };
    let mugs: Vec<&Mug> = p.assets.split(split).take(a.mugs).collect();
    let mut jobs = Vec::new();
    for (m, mug) in mugs.iter().enumerate() {
        for (r, id) in p.racks().iter().enumerate() {
            let rack = p.served_rack(id).context("a served rack")?;
            for h in 0..rack.hooks.len() {
                for t in 0..a.trials {
                    let seed = ((m as u64 * 1000 + r as u64) * 10 + h as u64) * 1000 + t;
                    jobs.push((*mug, rack, h, seed));
                }
            }
        }
    }
    eprintln!("{} trials …", jobs.len());
    let rows: Vec<Row> = jobs
        .par_iter()
        .filter_map(|&(mug, rack, h, seed)| trial(&p, mug, rack, h, seed, &a))
        .collect();
    for seen in [true, false] {
        let r: Vec<&Row> = rows.iter().filter(|r| r.seen == seen).collect();
        report(if seen { "handle seen" } else { "handle hidden" }, &r);
        if a.estimate {
            by_pose_error(&r);
        }
    }
    Ok(())
}

/// The instruction that names hook `h` of `rack` by an attribute (its label as a fallback).
fn naming(rack: &Rack, h: usize) -> String {
    let facts = RackFacts::of(rack);
    facts
        .valid()
        .into_iter()
        .find(|s| ground(s, &facts).ok().and_then(|g| g.hook) == Some(h))
        .unwrap_or_else(|| lhgd_engine::language::sentence(&rack.hooks[h].label))
}

fn trial(p: &Pipeline, mug: &Mug, rack: &Rack, h: usize, seed: u64, a: &Args) -> Option<Row> {
    let (hidden_only, estimate) = (a.hidden_only, a.estimate);
    let opts = CloudOptions {
        noise_std: 0.001,
        single_view: 1.0,
        outliers: 0.01,
        ..CloudOptions::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let scene = RandomScene::draw(mug, &EVAL_PLACEMENT, &opts, &mut rng);
    let truth = scene.mug_pose;
    let local: Vec<Vec3> = scene
        .cloud
        .iter()
        .map(|&q| truth.inverse_transform_point(q))
        .collect();
    if hidden_only && handle_seen(mug, &local) {
        return None;
    }
    let sign = if seed.is_multiple_of(2) { 1.0 } else { -1.0 };
    let given = compose(
        &truth,
        &lhgd_engine::geometry::pose(
            lhgd_engine::geometry::Rot::from_rotation_z((sign * a.yaw_off_deg).to_radians()),
            Vec3::ZERO,
        ),
    );
    let mut q = GoalQuery {
        rack: rack.meta.id.clone(),
        rack_pose: scene.rack_pose,
        mug_pose: (!estimate).then_some(given),
        known_mug: None,
        instruction: Instruction::Text(naming(rack, h)),
        cloud: scene.cloud.clone(),
        k: 8,
        seed,
        skip_gdc: false,
        deadline: None,
    };
    let mug_solid = MeshSolid::of_mug(mug);
    let rack_solid = MeshSolid::of_rack(rack);
    let judge = |g: &Pose| {
        let threads = hook_through_handle(mug, g, rack, h, &scene.rack_pose);
        (threads, penetration(&mug_solid, g, &rack_solid, &scene.rack_pose))
    };
    let unknown = p.plan(std::slice::from_ref(&q)).remove(0);
    q.skip_gdc = true;
    let raw = p.plan(std::slice::from_ref(&q)).remove(0);
    q.skip_gdc = false;
    q.known_mug = Some(mug.meta.id.clone());
    let known = p.plan(std::slice::from_ref(&q)).remove(0);
    let rod = rack
        .meta
        .params
        .as_ref()
        .and_then(|rp| rp.hooks.get(h))
        .map(|hp| match hp.section {
            Section::Round { radius } => radius,
            Section::Rect { thickness, .. } => 0.5 * thickness,
        });
    let opening = mug.meta.handle_opening;
    let completed = CompletedMug::from_cloud(&local, p.config.gdc.unknown_mug_margin);
    let in_given: Vec<Vec3> = scene
        .cloud
        .iter()
        .map(|&q| given.inverse_transform_point(q))
        .collect();
    let t0 = std::time::Instant::now();
    let completed_in_given = CompletedMug::from_cloud(&in_given, p.config.gdc.unknown_mug_margin);
    let completion_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t0 = std::time::Instant::now();
    let estimated = estimate.then(|| estimate_mug_pose(&scene.cloud).ok());
    let estimate_ms = estimate.then(|| t0.elapsed().as_secs_f64() * 1e3);
    let mut row = Row {
        completion_ms,
        estimate_ms,
        seen: handle_seen(mug, &local),
        play: opening.zip(rod).map(|(o, r)| o.clearance - r),
        clearance_error: opening.zip(completed.as_ref()).map(|(o, c)| {
            let centre = Vec3::from_array(o.centre);
            -c.depth(centre) - o.clearance
        }),
        pose_error: estimated.flatten().map(|e| {
            (
                geodesic_deg(e.rotation, truth.rotation),
                e.translation.distance(truth.translation),
            )
        }),
        refused: unknown.is_err(),
        frame_yaw_deg: completed_in_given.map(|c| {
            let x = c.to_local().inverse().rotation * Vec3::X;
            let true_x = (given.inverse() * truth).rotation * Vec3::X;
            x.y.atan2(x.x).to_degrees() - true_x.y.atan2(true_x.x).to_degrees()
        }),
        ..Row::default()
    };
    if let Ok(k) = known {
        let (th, d) = judge(&compose(&k.candidates[0].delta, &truth));
        row.ok_known = th && d <= OVERLAP_TOL;
    }
    let Ok(answer) = unknown else { return Some(row) };
    let goals: Vec<Pose> = answer
        .candidates
        .iter()
        .map(|c| compose(&c.delta, &truth))
        .collect();
    row.candidates = goals
        .iter()
        .map(|g| {
            let (th, d) = judge(g);
            (th, d <= OVERLAP_TOL)
        })
        .collect();
    let model_says = |g: &Pose| {
        let m = completed.as_ref()?;
        let mut any = false;
        for hook in &rack.hooks {
            let line = hook
                .centreline
                .iter()
                .map(|&c| g.inverse_transform_point(scene.rack_pose.transform_point(c)));
            any |= m.threaded_by(line)?;
        }
        Some(any)
    };
    if let Ok(raw) = &raw {
        row.raw = raw
            .candidates
            .iter()
            .map(|c| {
                let g = compose(&c.delta, &truth);
                (
                    hook_through_handle(mug, &g, rack, h, &scene.rack_pose),
                    model_says(&g),
                )
            })
            .collect();
    }
    row.model_threads = goals.iter().map(model_says).collect();
    let (th, d) = judge(&goals[0]);
    row.threads = th;
    row.ok_unknown = th && d <= OVERLAP_TOL;
    if !row.ok_unknown && th {
        // The deepest rack surface point inside the true mug, mug frame.
        let rack_in_mug = goals[0].inverse() * scene.rack_pose;
        let (depth, at) = rack
            .mesh
            .sample_surface(60_000, &mut ChaCha8Rng::seed_from_u64(3))
            .into_iter()
            .map(|s| rack_in_mug.transform_point(s))
            .map(|s| (mug_solid.depth(s), s))
            .fold((0.0, Vec3::ZERO), |a, b| if b.0 > a.0 { b } else { a });
        if depth > 0.0
            && let (Some(handle), Some(params)) = (&mug.handle, &mug.meta.params)
        {
            let n = handle.points.len();
            let from_centreline = (0..n)
                .map(|i| segment_distance(at, handle.points[i], handle.points[(i + 1) % n]))
                .fold(Real::INFINITY, Real::min);
            row.deep_in_handle = from_centreline < params.handle_radius + 0.002;
            row.model_depth = completed.as_ref().map_or(-1.0, |c| c.depth(at));
        }
    }
    Some(row)
}

/// Success split by the estimated pose's rotation error.
fn by_pose_error(r: &[&Row]) {
    let edges = [0.0, 2.0, 5.0, 10.0, 20.0, 45.0, 135.0, Real::INFINITY];
    let mut line = String::from("  by the estimate's rotation error (°):");
    let refused = r.iter().filter(|x| x.pose_error.is_none()).count();
    let refused_by_pipeline = r.iter().filter(|x| x.refused).count();
    line += &format!(" not estimated {refused} (pipeline refused {refused_by_pipeline});");
    for w in edges.windows(2) {
        let bin: Vec<&&Row> = r
            .iter()
            .filter(|x| x.pose_error.is_some_and(|(d, _)| d >= w[0] && d < w[1]))
            .collect();
        if bin.is_empty() {
            continue;
        }
        let ok = bin.iter().filter(|x| x.ok_unknown).count();
        let ok_known = bin.iter().filter(|x| x.ok_known).count();
        let mut mm: Vec<Real> = bin
            .iter()
            .filter_map(|x| x.pose_error)
            .map(|e| e.1 * 1e3)
            .collect();
        mm.sort_by(Real::total_cmp);
        line += &format!(
            " [{}, {}): {} trials, {:.0} % / {:.0} % (exact mesh), origin off {:.1} mm (median);",
            w[0],
            w[1],
            bin.len(),
            100.0 * ok as f64 / bin.len() as f64,
            100.0 * ok_known as f64 / bin.len() as f64,
            mm[mm.len() / 2]
        );
    }
    println!("{line}");
}

fn segment_distance(p: Vec3, a: Vec3, b: Vec3) -> Real {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
    p.distance(a + ab * t)
}

fn pct(k: usize, n: usize) -> String {
    format!("{k}/{n} ({:.1} %)", 100.0 * k as f64 / n.max(1) as f64)
}

fn report(what: &str, r: &[&Row]) {
    let n = r.len();
    println!(
        "{what}: {n} trials; top-1 unknown mug {}, exact mesh {}",
        pct(r.iter().filter(|x| x.ok_unknown).count(), n),
        pct(r.iter().filter(|x| x.ok_known).count(), n)
    );
    let mut why: BTreeMap<&str, usize> = BTreeMap::new();
    for f in r.iter().filter(|x| !x.ok_unknown) {
        let c = match (f.threads, f.deep_in_handle, f.model_depth > 0.0) {
            (false, _, _) => "no hook through the handle",
            (true, true, false) => "threaded, sunk into the handle where the model had no material",
            (true, true, true) => "threaded, sunk into the handle where the model had material",
            (true, false, false) => "threaded, sunk into the body where the model had no material",
            (true, false, true) => "threaded, sunk into the body where the model had material",
        };
        *why.entry(c).or_default() += 1;
    }
    for (c, k) in &why {
        println!("  {c}: {k}");
    }
    let any = r
        .iter()
        .filter(|x| x.candidates.iter().any(|c| c.0 && c.1))
        .count();
    println!("  some candidate of the 8 threaded and free: {}", pct(any, n));
    print_times("completing the view", r.iter().map(|x| x.completion_ms).collect());
    print_times(
        "estimating the frame",
        r.iter().filter_map(|x| x.estimate_ms).collect(),
    );
    let mut yaw: Vec<Real> = r.iter().filter_map(|x| x.frame_yaw_deg).map(Real::abs).collect();
    yaw.sort_by(Real::total_cmp);
    if !yaw.is_empty() {
        let q = |f: f64| yaw[((yaw.len() - 1) as f64 * f) as usize];
        println!(
            "  the completed model's handle direction off the true one (°): median {:.1}, p90 {:.1}, max {:.1}",
            q(0.5),
            q(0.9),
            q(1.0)
        );
    }
    let missed: Vec<&&Row> = r.iter().filter(|x| !x.ok_unknown && !x.threads).collect();
    let raw_threaded = missed.iter().filter(|x| x.raw.iter().any(|c| c.0)).count();
    let raw_said = missed
        .iter()
        .filter(|x| x.raw.iter().any(|c| c.0 && c.1 == Some(true)))
        .count();
    let no_opening = missed
        .iter()
        .filter(|x| x.raw.iter().any(|c| c.0) && x.raw.iter().all(|c| c.1.is_none()))
        .count();
    println!(
        "  of those with a raw sample threaded, the completed handle enclosed no opening in {no_opening}"
    );
    let raw_all: usize = r.iter().map(|x| x.raw.iter().filter(|c| c.0).count()).sum();
    let raw_n: usize = r.iter().map(|x| x.raw.len()).sum();
    println!(
        "  raw samples (no GDC) threaded: {}; of the {} trials with no hook through the handle, some raw sample threaded in {}, one the model also called threaded in {}",
        pct(raw_all, raw_n),
        missed.len(),
        raw_threaded,
        raw_said
    );
    let open = r
        .iter()
        .filter(|x| x.model_threads.iter().any(Option::is_some))
        .count();
    let mut confusion = [[0usize; 2]; 2];
    for x in r {
        for (c, said) in x.candidates.iter().zip(&x.model_threads) {
            if let Some(said) = said {
                confusion[c.0 as usize][*said as usize] += 1;
            }
        }
    }
    println!(
        "  completed handle encloses an opening: {}; candidates truly threaded: model says so {} / not {}; truly not: model says threaded {} / not {}",
        pct(open, n),
        confusion[1][1],
        confusion[1][0],
        confusion[0][1],
        confusion[0][0]
    );
    let mut err: Vec<Real> = r
        .iter()
        .filter_map(|x| x.clearance_error)
        .filter(|e| e.abs() < 0.1)
        .collect();
    err.sort_by(Real::total_cmp);
    if !err.is_empty() {
        let q = |f: f64| err[((err.len() - 1) as f64 * f) as usize] * 1e3;
        println!(
            "  the model's clearance at the true opening's centre less the true one (mm): p10 {:.1}, median {:.1}, p90 {:.1}",
            q(0.1),
            q(0.5),
            q(0.9)
        );
    }
    let edges = [Real::NEG_INFINITY, 0.001, 0.003, 0.005, 0.007, Real::INFINITY];
    let mut line = String::from("  by free play (clearance − rod half-thickness, mm):");
    for w in edges.windows(2) {
        let bin: Vec<&&Row> = r
            .iter()
            .filter(|x| x.play.is_some_and(|p| p >= w[0] && p < w[1]))
            .collect();
        if bin.is_empty() {
            continue;
        }
        let ok = bin.iter().filter(|x| x.ok_unknown).count();
        let ok_known = bin.iter().filter(|x| x.ok_known).count();
        line += &format!(
            " [{:.0}, {:.0}): {} trials, {:.0} % / {:.0} % (exact mesh);",
            w[0] * 1e3,
            w[1] * 1e3,
            bin.len(),
            100.0 * ok as f64 / bin.len() as f64,
            100.0 * ok_known as f64 / bin.len() as f64
        );
    }
    println!("{line}");
}

/// The median and p90 of `ms`, a step's times (ms) while the probe's other
/// trials run; nothing when there are none.
fn print_times(what: &str, mut ms: Vec<f64>) {
    ms.sort_by(f64::total_cmp);
    if !ms.is_empty() {
        println!(
            "  {what} (ms, while the probe's other trials run): median {:.2}, p90 {:.2}",
            ms[ms.len() / 2],
            ms[ms.len() * 9 / 10]
        );
    }
}
