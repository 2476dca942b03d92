//! `lhgd eval`: the paper's experiments (§VI) over the one engine code path,
//! `Pipeline::plan` — Tables I–III and Fig. 9 — judged as the robot would
//! live them, plus the settings table (sensor, pose, mesh knowledge).
//!
//! A trial: a random rack pose and a random true initial mug pose (seeded by
//! the trial), the mug observed there by the project's one sensor model
//! (`dataset::samples::observe`), the pipeline asked twice (K raw samples;
//! K after GDC). The robot applies each answer's ΔT to the *real* mug, so
//! every verdict judges ΔT ∘ T_true, whatever pose was given or estimated.
//! Success = the hook threads the handle (crossing test) and the meshes
//! interpenetrate by ≤ 0.5 mm by the independent mesh judge
//! ([`crate::judge`]), not the solver's own separating-axis test. The rapier
//! drop test runs on every top-1 answer, whatever its geometric verdict.
//! Held-out mugs a model was trained on cannot be evaluated (checked from
//! each model's `config.json`).

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use burn::prelude::Device;
use indicatif::{ParallelProgressIterator, ProgressBar, ProgressStyle};
use lhgd_engine::gdc::GdcParams;
use lhgd_engine::geometry::{Pose, Vec3, compose, geodesic_deg, inverse, pose, pose_from_array, so3_exp};
use lhgd_engine::language::{ARBITRARY, RackFacts, ground, sentence};
use lhgd_engine::model::CONFIG_FILE;
use lhgd_engine::pipeline::{Candidate, GoalQuery, Instruction, Pipeline, PipelineConfig};
use lhgd_engine::scene::import::{ImportOptions, import_mug};
use lhgd_engine::scene::mug::MugSplit;
use lhgd_engine::scene::rack_family::RackSplit;
use lhgd_engine::scene::success::{OVERLAP_TOL, hook_through_handle};
use lhgd_engine::scene::{AssetLibrary, HangSide, Mug, Rack};
use lhgd_shared::limits;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde_json::{Value, json};

use crate::awkward;
use crate::dataset::demos::{DemoParams, Variant, demos_for_pair, pair_rng};
use crate::dataset::samples::{CloudOptions, Placement, RandomScene};
use crate::judge::{MeshSolid, clear_by, penetration};
use crate::physics::drop_test;
use crate::plot::{Chart, Series};

/// Where a trial puts the rack and the true mug: the rack as in training, the
/// mug in one quadrant beside it (a part of the training range).
pub const EVAL_PLACEMENT: Placement = Placement {
    rack_yaw: (-3.1, 3.1),
    rack_x: (0.4, 0.8),
    rack_y: (-0.3, 0.3),
    mug_x: (0.2, 0.4),
    mug_y: (-0.4, -0.2),
    mug_z: (0.05, 0.25),
};

/// `lhgd eval` flags.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long, default_value = "assets")]
    pub assets: PathBuf,
    /// The folder of the models compared: `lhgd/`, `lhgd_ds1/`, `regression/`
    /// (and, where trained, `lhgd_nolang/`, `regression_ds1/`).
    #[arg(long, default_value = "assets/weights")]
    pub models: PathBuf,
    /// Refused: `--weights` is one model's folder; eval takes `--models`.
    #[arg(long, hide = true)]
    pub weights: Option<PathBuf>,
    /// Trials per (mug, rack, instruction) combination.
    #[arg(long, default_value_t = 10)]
    pub trials: usize,
    #[arg(long, default_value_t = 8)]
    pub k: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// One rack, one seen and one unseen mug, 1 trial each: minutes, same code.
    #[arg(long)]
    pub quick: bool,
    /// Comma-separated subset: settings,table1,table2,table3,fig9,racks,steps.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Output folder: EVAL.md, eval.json, fig9.png.
    #[arg(long, default_value = "eval")]
    pub out: PathBuf,
    /// Also write the report to this file (e.g. EVAL.md), keeping its
    /// section headed "## Commentary (kept by `lhgd eval`)".
    #[arg(long)]
    pub report: Option<PathBuf>,
}

impl Args {
    /// Trials per combination: one under `--quick`.
    fn trials(&self) -> usize {
        if self.quick { 1 } else { self.trials }
    }

    /// The K a daemon answers with unless a request or its config asks for
    /// another (the K a user gets out of the box); `--k` under `--quick`, so
    /// the smoke run adds no rows.
    fn daemon_k(&self) -> usize {
        if self.quick { self.k } else { limits::DEFAULT_K }
    }
}

/// The heading that starts the part of a report `lhgd eval` keeps: everything
/// from this line on is commentary written by people, carried over unchanged.
pub const COMMENTARY: &str = "## Commentary (kept by `lhgd eval`)";

/// What the cloud of a trial is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Cloud {
    /// The whole surface, noise-free (the paper's simulator).
    Full,
    /// One depth camera's view, 1 mm noise, 1 % flying pixels (a user's sensor).
    SingleView,
}

/// What the pipeline is told of the mug's initial pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Given {
    True,
    /// Off by 5° about a random axis and 5 mm in a random direction.
    Perturbed,
    /// Nothing: the pipeline estimates it from the cloud.
    Estimated,
}

/// Everything a trial's observation depends on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Setting {
    cloud: Cloud,
    given: Given,
    /// What GDC checks collisions with.
    mesh: MeshGiven,
}

/// The collision model of a trial's mug.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum MeshGiven {
    /// None: the completed cloud (a user's mug without a mesh).
    Unknown,
    /// The mug's exact mesh: privileged.
    Exact,
    /// The mug's mesh written in an awkward form (`lab::awkward`) and brought
    /// back by `lhgd mug import`: what a user with a mesh of their mug has.
    Imported,
}

/// The id an imported copy of mug `id` is served under.
fn imported_id(id: &str) -> String {
    format!("{id}_imported")
}

/// The user's setting, the primary one: their own mug (no mesh), one camera view, pose given.
const USER: Setting = Setting {
    cloud: Cloud::SingleView,
    given: Given::True,
    mesh: MeshGiven::Unknown,
};

impl Setting {
    fn label(&self) -> String {
        let cloud = match self.cloud {
            Cloud::Full => "full cloud",
            Cloud::SingleView => "single view + 1 mm noise",
        };
        let given = match self.given {
            Given::True => "pose given",
            Given::Perturbed => "pose off by 5°/5 mm",
            Given::Estimated => "pose estimated",
        };
        let mesh = match self.mesh {
            MeshGiven::Exact => "known mesh (privileged)",
            MeshGiven::Unknown => "unknown mug",
            MeshGiven::Imported => "mesh imported from an awkward file",
        };
        let privileged = if self.cloud == Cloud::Full {
            " (privileged)"
        } else {
            ""
        };
        format!("{cloud}{privileged}, {given}, {mesh}")
    }

    fn cloud_options(&self) -> CloudOptions {
        match self.cloud {
            Cloud::Full => CloudOptions::default(),
            Cloud::SingleView => CloudOptions {
                noise_std: 0.001,
                single_view: 1.0,
                outliers: 0.01,
                ..CloudOptions::default()
            },
        }
    }
}

/// The instructions of a rack (text or a raw embedding, with the hook each
/// must reach; `None` = either) for one experiment.
type Sentences<'a> = dyn Fn(&Rack) -> Vec<Case> + 'a;

/// One instruction of an experiment: what is sent, how it reads, the hook it must reach.
type Case = (Instruction, String, Option<usize>);

#[derive(Debug, Clone)]
struct Trial {
    mug: String,
    rack: String,
    instruction: Instruction,
    /// How the instruction reads in the report (and identifies the combination).
    said: String,
    hook: Option<usize>,
    seed: u64,
    setting: Setting,
}

#[derive(Debug, Clone, Default)]
struct Outcome {
    /// The (mug, rack, instruction) combination, for intervals over combinations.
    combo: (String, String, String),
    rejected: bool,
    /// One raw sample (no correction, not ranked): the paper's SR_nt.
    nt_one: bool,
    /// The top-ranked of K raw samples.
    nt_top: bool,
    /// The top candidate after GDC.
    total: bool,
    /// The top candidate after GDC, released in rapier: still hangs on the right hook.
    drop: bool,
    /// How far the mug moved while settling (m), when it still hangs.
    settle: Option<f64>,
    right_hook: bool,
    /// The hook and side the top candidate threads, if any (mode collapse shows here).
    threaded: Option<(usize, HangSide)>,
    iterations: f64,
    eps_r: f64,
    eps_t: f64,
    ms: f64,
    /// The collision model's flag against the judge, for the one raw sample
    /// and the top answer: (true penetration; or −2 mm when clear by at least
    /// [`CONTACT_BAND`], 0 when closer; flagged).
    flag_raw: Option<(f64, bool)>,
    flag_top: Option<(f64, bool)>,
    /// Whether the cloud showed the handle ([`crate::judge::handle_seen`]).
    handle_seen: bool,
    /// Whether the answer said the cloud shows no handle
    /// (`GoalAnswer::handle_seen` false: the wire's `HANDLE_NOT_SEEN`).
    said_unseen: bool,
}

/// Poses within this distance of contact (m) count apart in the collision
/// model's confusion: a 1 mm sensor cannot tell 1 mm of overlap from 1 mm of gap.
const CONTACT_BAND: f64 = 0.001;

/// (flagged, n) of the truly deep poses, (kept free, n) of the truly clear ones.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Confusion {
    deep: (usize, usize),
    clear: (usize, usize),
}

impl Confusion {
    fn of(checks: impl Iterator<Item = (f64, bool)>) -> Confusion {
        let mut c = Confusion::default();
        for (truth, flagged) in checks {
            if truth > CONTACT_BAND {
                c.deep.1 += 1;
                c.deep.0 += flagged as usize;
            } else if truth < -CONTACT_BAND {
                c.clear.1 += 1;
                c.clear.0 += !flagged as usize;
            }
        }
        c
    }

    fn cell(pair: (usize, usize)) -> String {
        if pair.1 == 0 {
            "–".into()
        } else {
            format!(
                "{}/{} ({:.0} %)",
                pair.0,
                pair.1,
                100.0 * pair.0 as f64 / pair.1 as f64
            )
        }
    }
}

/// A Wilson 95 % interval for `p` over `n` independent units.
fn wilson(p: f64, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.96f64;
    let n = n as f64;
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z * ((p * (1.0 - p) / n) + z * z / (4.0 * n * n)).sqrt() / d;
    ((c - h).max(0.0), (c + h).min(1.0))
}

/// The mean of each metric over trials, as a table row.
#[derive(Debug, Clone, Default)]
struct Row {
    label: String,
    n: usize,
    /// Distinct (mug, rack, instruction) combinations: the unit of the intervals.
    combos: usize,
    sr_nt: f64,
    nt_top: f64,
    sr_total: f64,
    ci: (f64, f64),
    drop: f64,
    settle_mm: f64,
    right_hook: f64,
    t_avg: f64,
    eps_r: f64,
    eps_t: f64,
    rejected: f64,
    ms: f64,
    /// Top candidates per (hook, side).
    modes: BTreeMap<String, usize>,
    flag_raw: Confusion,
    flag_top: Confusion,
    /// Fraction of trials whose cloud showed the handle, and SR_total among
    /// those that did and those that did not (NaN when none).
    handle_seen: f64,
    sr_seen: f64,
    sr_hidden: f64,
    /// The answer's "handle not seen" against the truth: (said, n) of the
    /// answered trials whose cloud truly hides the handle, (not said, n) of
    /// those that show it; SR_total of the answers that did not say it.
    said_hidden: (usize, usize),
    unsaid_seen: (usize, usize),
    sr_unsaid: f64,
}

fn summarise(label: &str, o: &[Outcome]) -> Row {
    let n = o.len();
    let answered: Vec<&Outcome> = o.iter().filter(|x| !x.rejected).collect();
    let frac = |f: &dyn Fn(&Outcome) -> bool| o.iter().filter(|x| f(x)).count() as f64 / n.max(1) as f64;
    let mean = |f: &dyn Fn(&Outcome) -> f64| {
        answered.iter().map(|x| f(x)).sum::<f64>() / answered.len().max(1) as f64
    };
    // T_avg as the paper: mean correction iterations of the successful trials.
    let succ: Vec<&&Outcome> = answered.iter().filter(|x| x.total).collect();
    let settled: Vec<f64> = o.iter().filter_map(|x| x.settle).collect();
    let combos = o.iter().map(|x| &x.combo).collect::<HashSet<_>>().len();
    let sr_total = frac(&|x| x.total);
    let mut modes = BTreeMap::new();
    for x in &answered {
        let key = match x.threaded {
            Some((h, side)) => format!("hook {h}, {side:?}"),
            None => "no hook".into(),
        };
        *modes.entry(key).or_insert(0) += 1;
    }
    Row {
        label: label.into(),
        n,
        combos,
        sr_nt: frac(&|x| x.nt_one),
        nt_top: frac(&|x| x.nt_top),
        sr_total,
        ci: wilson(sr_total, combos),
        drop: frac(&|x| x.drop),
        settle_mm: settled.iter().sum::<f64>() / settled.len().max(1) as f64 * 1e3,
        right_hook: frac(&|x| x.right_hook),
        t_avg: succ.iter().map(|x| x.iterations).sum::<f64>() / succ.len().max(1) as f64,
        eps_r: mean(&|x| x.eps_r),
        eps_t: mean(&|x| x.eps_t),
        rejected: frac(&|x| x.rejected),
        ms: mean(&|x| x.ms),
        modes,
        flag_raw: Confusion::of(o.iter().filter_map(|x| x.flag_raw)),
        flag_top: Confusion::of(o.iter().filter_map(|x| x.flag_top)),
        handle_seen: frac(&|x| x.handle_seen),
        sr_seen: rate_among(o, |x| x.handle_seen),
        sr_hidden: rate_among(o, |x| !x.handle_seen),
        said_hidden: count_pair(&answered, |x| !x.handle_seen, |x| x.said_unseen),
        unsaid_seen: count_pair(&answered, |x| x.handle_seen, |x| !x.said_unseen),
        sr_unsaid: rate_among(o, |x| !x.rejected && !x.said_unseen),
    }
}

/// (how many of those `of` selects are also `hit`, how many it selects).
fn count_pair(
    o: &[&Outcome],
    of: impl Fn(&Outcome) -> bool,
    hit: impl Fn(&Outcome) -> bool,
) -> (usize, usize) {
    let sel: Vec<&&Outcome> = o.iter().filter(|x| of(x)).collect();
    (sel.iter().filter(|x| hit(x)).count(), sel.len())
}

/// SR_total among the trials `of` selects (NaN when none): those whose cloud
/// did or did not show the handle, or the answers that did not say it was hidden.
fn rate_among(o: &[Outcome], of: impl Fn(&Outcome) -> bool) -> f64 {
    let of: Vec<&Outcome> = o.iter().filter(|x| of(x)).collect();
    if of.is_empty() {
        return f64::NAN;
    }
    of.iter().filter(|x| x.total).count() as f64 / of.len() as f64
}

fn row_json(r: &Row) -> Value {
    json!({"label": r.label, "trials": r.n, "combinations": r.combos, "sr_nt_one_sample": r.sr_nt,
           "top1_raw": r.nt_top, "sr_total": r.sr_total, "sr_total_wilson95": [r.ci.0, r.ci.1],
           "drop_test": r.drop, "settle_mm": r.settle_mm, "right_hook": r.right_hook, "t_avg": r.t_avg,
           "eps_r_deg": r.eps_r, "eps_t_m": r.eps_t, "rejected": r.rejected, "latency_ms": r.ms,
           "top1_modes": r.modes, "handle_seen": r.handle_seen,
           "sr_total_handle_seen": r.sr_seen, "sr_total_handle_hidden": r.sr_hidden,
           "handle_not_seen_flag": {"truly_hidden_said": r.said_hidden.0, "truly_hidden": r.said_hidden.1,
                                    "truly_seen_not_said": r.unsaid_seen.0, "truly_seen": r.unsaid_seen.1,
                                    "sr_total_not_said": r.sr_unsaid},
           "collision_flags": {
               "one_raw_sample": {"deep_flagged": r.flag_raw.deep.0, "deep": r.flag_raw.deep.1,
                                  "clear_kept_free": r.flag_raw.clear.0, "clear": r.flag_raw.clear.1},
               "top_answer": {"deep_flagged": r.flag_top.deep.0, "deep": r.flag_top.deep.1,
                              "clear_kept_free": r.flag_top.clear.0, "clear": r.flag_top.clear.1}}})
}

/// Physics demos (rack frame) per (mug, rack, hook): the ground truth of ε_R, ε_t.
struct Demos {
    poses: HashMap<(String, String, usize), Vec<Pose>>,
}

impl Demos {
    fn build(assets: &AssetLibrary, mugs: &[&Mug], racks: &[&Rack], seed: u64) -> Demos {
        let params = DemoParams::new(5, Variant::Ds2, seed);
        let pairs: Vec<(usize, usize, usize)> = mugs
            .iter()
            .enumerate()
            .flat_map(|(mi, _)| {
                racks
                    .iter()
                    .enumerate()
                    .flat_map(move |(ri, r)| (0..r.hooks.len()).map(move |h| (mi, ri, h)))
            })
            .collect();
        let bar = progress(pairs.len(), "physics demos (mug, rack, hook)");
        let poses = pairs
            .par_iter()
            .progress_with(bar.clone())
            .map(|&(mi, ri, h)| {
                let mug_index = assets
                    .mugs
                    .iter()
                    .position(|m| m.meta.id == mugs[mi].meta.id)
                    .unwrap_or(mi);
                let rack_index = assets
                    .racks
                    .iter()
                    .position(|r| r.meta.id == racks[ri].meta.id)
                    .unwrap_or(ri);
                let mut rng = pair_rng(seed, mug_index, rack_index, h);
                let (demos, _) = demos_for_pair(mugs[mi], racks[ri], h, &params, &mut rng);
                let poses = demos
                    .iter()
                    .filter_map(|d| pose_from_array(d.goal).ok())
                    .collect();
                ((mugs[mi].meta.id.clone(), racks[ri].meta.id.clone(), h), poses)
            })
            .collect();
        bar.finish();
        Demos { poses }
    }

    /// ε_R (degrees), ε_t (m) of `p` (rack frame) to the nearest demo of `hooks`.
    fn error(&self, mug: &str, rack: &str, hooks: &[usize], p: &Pose) -> Option<(f64, f64)> {
        hooks
            .iter()
            .filter_map(|&h| self.poses.get(&(mug.to_string(), rack.to_string(), h)))
            .flatten()
            .map(|d| {
                let r = geodesic_deg(p.rotation, d.rotation) as f64;
                let t = p.translation.distance(d.translation) as f64;
                (r, t)
            })
            // Nearest by 1 cm ≙ 10°.
            .min_by(|a, b| (a.0 / 10.0 + a.1 / 0.01).total_cmp(&(b.0 / 10.0 + b.1 / 0.01)))
    }
}

/// The independent judge's solids, built once per evaluated mug and rack.
struct Judges {
    mugs: HashMap<String, MeshSolid>,
    racks: HashMap<String, MeshSolid>,
}

impl Judges {
    fn build(mugs: &[&Mug], racks: &[&Rack]) -> Judges {
        Judges {
            mugs: mugs
                .par_iter()
                .map(|m| (m.meta.id.clone(), MeshSolid::of_mug(m)))
                .collect(),
            racks: racks
                .iter()
                .map(|r| (r.meta.id.clone(), MeshSolid::of_rack(r)))
                .collect(),
        }
    }
}

/// Which way the mug's opening faces along hook `h` (the dataset's convention).
fn side_of(goal: &Pose, rack: &Rack, rack_pose: &Pose, h: usize) -> HangSide {
    let (_, d) = rack.hooks[h].point_at(0.5);
    crate::dataset::demos::side_of(&compose(&inverse(rack_pose), goal), d)
}

fn run_trial(p: &Pipeline, judges: &Judges, demos: &Demos, t: &Trial, k: usize) -> Outcome {
    let combo = (t.mug.clone(), t.rack.clone(), t.said.clone());
    let assets = &p.assets;
    let (Ok(mug), Some(rack), Some(mug_solid), Some(rack_solid)) = (
        assets.mug(&t.mug),
        p.served_rack(&t.rack),
        judges.mugs.get(&t.mug),
        judges.racks.get(&t.rack),
    ) else {
        return Outcome {
            combo,
            rejected: true,
            ..Outcome::default()
        };
    };
    let mut rng = ChaCha8Rng::seed_from_u64(t.seed);
    let RandomScene {
        rack_pose,
        mug_pose: true_pose,
        cloud,
    } = RandomScene::draw(mug, &EVAL_PLACEMENT, &t.setting.cloud_options(), &mut rng);
    let handle_seen = crate::judge::handle_seen(
        mug,
        &cloud
            .iter()
            .map(|p| true_pose.inverse_transform_point(*p))
            .collect::<Vec<_>>(),
    );
    let given = match t.setting.given {
        Given::True => Some(true_pose),
        Given::Perturbed => {
            let axis = lhgd_engine::geometry::random_unit_vector(&mut rng);
            let shift = lhgd_engine::geometry::random_unit_vector(&mut rng) * 0.005;
            let turn = pose(so3_exp(axis * 5f32.to_radians()), Vec3::ZERO);
            let off = compose(&true_pose, &turn);
            Some(pose(off.rotation, off.translation + shift))
        }
        Given::Estimated => None,
    };
    // Which raw sample stands for "one sample" (the paper's SR_nt): drawn, not the top-ranked.
    let one = rng.random_range(0..k.max(1));
    let q = GoalQuery {
        rack: t.rack.clone(),
        rack_pose,
        mug_pose: given,
        known_mug: match t.setting.mesh {
            MeshGiven::Unknown => None,
            MeshGiven::Exact => Some(t.mug.clone()),
            MeshGiven::Imported => Some(imported_id(&t.mug)),
        },
        instruction: t.instruction.clone(),
        cloud,
        k,
        seed: t.seed,
        skip_gdc: true,
        deadline: None,
    };
    let started = Instant::now();
    let raw = p.plan(std::slice::from_ref(&q)).remove(0);
    let full = p.plan(&[GoalQuery { skip_gdc: false, ..q }]).remove(0);
    let ms = started.elapsed().as_secs_f64() * 1e3 / 2.0;
    let (Ok(raw), Ok(full)) = (raw, full) else {
        return Outcome {
            combo,
            rejected: true,
            ms,
            handle_seen,
            ..Outcome::default()
        };
    };
    // What the robot does: apply ΔT to the real mug.
    let robot = |c: &Candidate| compose(&c.delta, &true_pose);
    let threads =
        |g: &Pose| (0..rack.hooks.len()).find(|&h| hook_through_handle(mug, g, rack, h, &rack_pose));
    let on_named_hook = |g: &Pose| threads(g).is_some_and(|h| t.hook.is_none_or(|want| want == h));
    let judge =
        |g: &Pose| on_named_hook(g) && penetration(mug_solid, g, rack_solid, &rack_pose) <= OVERLAP_TOL;
    let best = full.candidates[0];
    let placed = robot(&best);
    let hooks: Vec<usize> = match t.hook {
        Some(h) => vec![h],
        None => (0..rack.hooks.len()).collect(),
    };
    let in_rack = compose(&inverse(&rack_pose), &placed);
    let (eps_r, eps_t) = demos
        .error(&t.mug, &t.rack, &hooks, &in_rack)
        .unwrap_or((f64::NAN, f64::NAN));
    // The collision model's verdict against the judge's (signed: depth, or
    // −gap), from the pose's penetration.
    let signed_from = |g: &Pose, d: f64| {
        if d > 0.0 {
            d
        } else if clear_by(mug_solid, g, rack_solid, &rack_pose, CONTACT_BAND as f32) {
            -2.0 * CONTACT_BAND
        } else {
            0.0
        }
    };
    let signed = |g: &Pose| signed_from(g, penetration(mug_solid, g, rack_solid, &rack_pose) as f64);
    // The top answer's penetration, once: for its verdict and its flag.
    let top_depth = penetration(mug_solid, &placed, rack_solid, &rack_pose);
    let flag_raw = raw.candidates.get(one).map(|c| (signed(&robot(c)), c.overlap));
    let flag_top = Some((signed_from(&placed, top_depth as f64), best.overlap));
    let d = drop_test(mug, &placed, rack, &rack_pose);
    let drop = d.hangs && t.hook.is_none_or(|h| d.hook == Some(h));
    Outcome {
        combo,
        rejected: false,
        nt_one: raw.candidates.get(one).is_some_and(|c| judge(&robot(c))),
        nt_top: judge(&robot(&raw.candidates[0])),
        total: on_named_hook(&placed) && top_depth <= OVERLAP_TOL,
        drop,
        settle: d
            .hangs
            .then(|| placed.translation.distance(d.final_pose.translation) as f64),
        right_hook: t.hook.is_none_or(|h| best.hook == h),
        threaded: threads(&placed).map(|h| (h, side_of(&placed, rack, &rack_pose, h))),
        iterations: best.iterations as f64,
        eps_r,
        eps_t,
        ms,
        flag_raw,
        flag_top,
        handle_seen,
        said_unseen: !full.handle_seen,
    }
}

fn load(assets: &Path, weights: &Path, gdc: GdcParams) -> Result<Pipeline> {
    load_steps(assets, weights, gdc, None)
}

/// [`load`] with `steps` respaced reverse-diffusion steps (`None` = as trained).
fn load_steps(assets: &Path, weights: &Path, gdc: GdcParams, steps: Option<usize>) -> Result<Pipeline> {
    let cfg = PipelineConfig {
        gdc,
        steps,
        ..PipelineConfig::defaults(assets.to_path_buf(), weights.to_path_buf())
    };
    Pipeline::load(cfg, &Device::flex()).with_context(|| format!("loading {}", weights.display()))
}

/// One held-out mug written in an awkward form and imported back.
struct ImportRecord {
    mug: String,
    form: String,
    /// The imported frame's error against the true one (°, mm), or why the
    /// import failed.
    outcome: std::result::Result<(f64, f64), String>,
}

/// Write each of `mugs` in one of [`awkward::FORMS`] (cycled, each at its own
/// seeded random pose), import it with `lhgd mug import`'s code, and return
/// the imported mugs (served as [`imported_id`]) with a record per mug.
fn import_held_out(mugs: &[&Mug], seed: u64, resolution: u32) -> Result<(Vec<Mug>, Vec<ImportRecord>)> {
    let dir = std::env::temp_dir().join(format!("lhgd-eval-import-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let bar = progress(mugs.len(), "importing held-out mugs from awkward files");
    // The import catches parry's panics; their messages would only clutter the log.
    let done: Vec<(Option<Mug>, ImportRecord)> = super::without_panic_messages(|| {
        mugs.par_iter()
            .enumerate()
            .map(|(i, mug)| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(i as u64);
                let form = awkward::FORMS[i % awkward::FORMS.len()];
                let record = |outcome| ImportRecord {
                    mug: mug.meta.id.clone(),
                    form: form.describe(),
                    outcome,
                };
                let written = match awkward::write(mug, form, &dir, &mug.meta.id, &mut rng) {
                    Ok(w) => w,
                    Err(e) => return (None, record(Err(e.to_string()))),
                };
                let opts = ImportOptions {
                    vhacd_resolution: resolution,
                    ..ImportOptions::new(&imported_id(&mug.meta.id))
                };
                let out = match import_mug(&written.path, &opts) {
                    Ok(imp) => {
                        let e = compose(&imp.file_to_mug, &written.mug_to_file);
                        let err = (
                            geodesic_deg(e.rotation, lhgd_engine::geometry::Rot::IDENTITY) as f64,
                            e.translation.length() as f64 * 1e3,
                        );
                        (Some(imp.mug), record(Ok(err)))
                    }
                    Err(e) => (None, record(Err(e.to_string()))),
                };
                bar.inc(1);
                out
            })
            .collect()
    });
    bar.finish_and_clear();
    let _ = std::fs::remove_dir_all(&dir);
    let (mugs, records): (Vec<_>, Vec<_>) = done.into_iter().unzip();
    Ok((mugs.into_iter().flatten().collect(), records))
}

/// One line per split of how the imports went.
fn import_summary(records: &[ImportRecord], of: &[&Mug]) -> String {
    let mine: Vec<&ImportRecord> = records
        .iter()
        .filter(|r| of.iter().any(|m| m.meta.id == r.mug))
        .collect();
    let ok: Vec<(f64, f64)> = mine
        .iter()
        .filter_map(|r| r.outcome.as_ref().ok().copied())
        .collect();
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let (mut deg, mut mm): (Vec<f64>, Vec<f64>) = ok.iter().copied().unzip();
    let (worst_deg, worst_mm) = (
        deg.iter().copied().fold(0.0, f64::max),
        mm.iter().copied().fold(0.0, f64::max),
    );
    let mut forms: Vec<&str> = mine.iter().map(|r| r.form.as_str()).collect();
    forms.sort_unstable();
    forms.dedup();
    let mut s = format!(
        "*Imported meshes*: {} of {} mugs imported from files written as {}; the imported frame is off the true one by {:.2}° / {:.2} mm (median), {:.2}° / {:.2} mm (worst).",
        ok.len(),
        mine.len(),
        forms.join("; "),
        med(&mut deg),
        med(&mut mm),
        worst_deg,
        worst_mm
    );
    for r in mine.iter().filter(|r| r.outcome.is_err()) {
        s += &format!(
            " {} ({}) failed: {}.",
            r.mug,
            r.form,
            r.outcome.as_ref().err().map_or("", |e| e.as_str())
        );
    }
    s + "\n\n"
}

/// What a model's `config.json` says it was trained on, checked against the
/// mugs evaluated as held out. A model trained on any of them is refused.
fn provenance(weights: &Path, lib: &AssetLibrary, held_out: &[&Mug]) -> Result<String> {
    let path = weights.join(CONFIG_FILE);
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let cfg: Value = serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let Some(trained) = cfg["notes"]["train_mug_digests"].as_object() else {
        return Ok(format!(
            "`{}`: trained before mugs were recorded in config.json — not verified to exclude the held-out mugs",
            weights.display()
        ));
    };
    let digests: HashSet<&str> = trained.values().filter_map(|v| v.as_str()).collect();
    for m in held_out {
        let d = crate::train::mug_digest(m);
        if digests.contains(d.as_str()) || trained.contains_key(&m.meta.id) {
            bail!(
                "{}: the model was trained on `{}`, which this evaluation holds out; \
                 retrain it on a dataset made by `lhgd dataset` (training split only)",
                path.display(),
                m.meta.id
            );
        }
    }
    let in_lib = lib
        .split(MugSplit::Train)
        .filter(|m| digests.contains(crate::train::mug_digest(m).as_str()))
        .count();
    Ok(format!(
        "`{}`: trained on {} mugs ({} of this library's training split), none of the {} held-out mugs evaluated",
        weights.display(),
        trained.len(),
        in_lib,
        held_out.len()
    ))
}

/// A progress bar of `len` steps labelled `what` (stderr; hidden when it is not a terminal).
fn progress(len: usize, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len as u64).with_style(
        ProgressStyle::with_template("{msg:>40} [{bar:30}] {pos}/{len} {elapsed}<{eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

fn run_trials(
    p: &Pipeline,
    judges: &Judges,
    demos: &Demos,
    trials: &[Trial],
    k: usize,
    what: &str,
) -> Vec<Outcome> {
    let bar = progress(trials.len(), what);
    let out = trials
        .par_iter()
        .progress_with(bar.clone())
        .map(|t| run_trial(p, judges, demos, t, k))
        .collect();
    bar.finish();
    out
}

fn pct(v: f64) -> String {
    format!("{:.1} %", v * 100.0)
}

/// `k` of `n` as a percentage (0 % of none).
fn pct_of(k: usize, n: usize) -> String {
    pct(k as f64 / n.max(1) as f64)
}

/// [`pct`], or a dash for a rate over no trials.
fn pct_or_dash(v: f64) -> String {
    if v.is_finite() { pct(v) } else { "–".into() }
}

/// SR_total with its Wilson 95 % interval over combinations.
fn pct_ci(r: &Row) -> String {
    format!(
        "{:.1} % [{:.0}–{:.0}]",
        r.sr_total * 100.0,
        r.ci.0 * 100.0,
        r.ci.1 * 100.0
    )
}

fn md_table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = format!(
        "| {} |\n|{}|\n",
        header.join(" | "),
        header.iter().map(|_| "---").collect::<Vec<_>>().join("|")
    );
    for r in rows {
        s += &format!("| {} |\n", r.join(" | "));
    }
    s
}

/// The commentary section of an existing report (from [`COMMENTARY`] on), if any.
fn kept_commentary(path: &Path) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    text.find(COMMENTARY).map(|i| text[i..].to_string())
}

/// One experiment's part of the report: its Markdown and its JSON rows.
struct Section {
    markdown: String,
    json: Vec<Value>,
}

/// What every experiment shares: the flags, the mugs and racks under test, the
/// models, the physics ground truth and the mesh judges. Each experiment is a
/// method returning its [`Section`]; `run` picks them (`--only`) and writes the report.
struct Bench<'a> {
    o: &'a Args,
    library: &'a AssetLibrary,
    seen: Vec<&'a Mug>,
    unseen: Vec<&'a Mug>,
    ood: Vec<&'a Mug>,
    /// The unseen instances Fig. 9 sweeps t_c over.
    fig9_mugs: Vec<&'a Mug>,
    racks: Vec<&'a Rack>,
    gdc: GdcParams,
    lhgd: Pipeline,
    regression: Option<Pipeline>,
    ds1: Option<Pipeline>,
    regression_ds1: Option<Pipeline>,
    nolang: Option<Pipeline>,
    demos: Demos,
    judges: Judges,
    /// The held-out mugs brought back from awkward files (the imported-mesh row).
    imports: Vec<ImportRecord>,
    /// The rack-general model and the racks it is tested on (issue #18).
    rack_general: Option<RackBench>,
}

/// What the racks experiment needs beyond the paper's: the rack-general
/// model, the held-out racks of the family, and their demos and judges.
struct RackBench {
    model: Pipeline,
    unseen: Vec<Rack>,
    ood: Vec<Rack>,
    demos: Demos,
    judges: Judges,
}

/// Tilt bins of the per-tilt table (degrees, lower bound inclusive).
const TILT_BINS: [(f32, f32); 5] = [
    (0.0, 10.0),
    (10.0, 20.0),
    (20.0, 30.0),
    (30.0, 35.0),
    (35.0, 90.0),
];

/// The tilt of hook `h` of rack `id` among `racks`, from its family parameters.
fn hook_tilt(racks: &[&Rack], id: &str, h: usize) -> Option<f32> {
    let r = racks.iter().find(|r| r.meta.id == id)?;
    Some(r.meta.params.as_ref()?.hooks.get(h)?.tilt_deg)
}

/// The outcomes of the trials `keep` selects.
fn outcomes_where(v: &[(Trial, Outcome)], keep: impl Fn(&Trial) -> bool) -> Vec<&Outcome> {
    v.iter().filter(|(t, _)| keep(t)).map(|(_, o)| o).collect()
}

/// The per-tilt table of the racks section: the user's setting on both kinds
/// of held-out racks, and the unseen racks' trials with and without the mesh.
fn per_tilt_rows(
    unseen: &[Rack],
    ood: &[Rack],
    user_unseen: &[(Trial, Outcome)],
    user_ood: &[(Trial, Outcome)],
    known_unseen: &[(Trial, Outcome)],
) -> Vec<Vec<String>> {
    let racks: Vec<&Rack> = unseen.iter().chain(ood).collect();
    let bin_of = |t: &Trial| {
        let tilt = hook_tilt(&racks, &t.rack, t.hook?)?;
        TILT_BINS.iter().position(|&(lo, hi)| tilt >= lo && tilt < hi)
    };
    // 0 / 0 is NaN: a dash for a bin with no trials.
    let rate = |o: &[&Outcome], f: fn(&Outcome) -> bool| {
        pct_or_dash(o.iter().filter(|x| f(x)).count() as f64 / o.len() as f64)
    };
    TILT_BINS
        .iter()
        .enumerate()
        .filter_map(|(b, &(lo, hi))| {
            let of = |v| outcomes_where(v, |t| bin_of(t) == Some(b));
            let both: Vec<&Outcome> = of(user_unseen).into_iter().chain(of(user_ood)).collect();
            if both.is_empty() {
                return None;
            }
            let label = if hi >= 90.0 {
                format!("≥ {lo:.0}° (out of family)")
            } else {
                format!("{lo:.0}–{hi:.0}°")
            };
            Some(vec![
                label,
                both.len().to_string(),
                rate(&both, |x| x.total),
                rate(&both, |x| x.drop),
                rate(&both, |x| x.nt_one),
                format!(
                    "{} / {}",
                    rate(&of(user_unseen), |x| x.total),
                    rate(&of(known_unseen), |x| x.total)
                ),
            ])
        })
        .collect()
}

/// Every instruction that picks one hook of `r` by what it looks like (the
/// phrasings grounding lists as valid), then "any hook".
fn attribute_cases(r: &Rack) -> Vec<Case> {
    let facts = RackFacts::of(r);
    facts
        .valid()
        .into_iter()
        .filter_map(|s| {
            let g = ground(&s, &facts).ok()?;
            Some((Instruction::Text(s.clone()), s, g.hook))
        })
        .collect()
}

/// The attribute word of a case's sentence ("place the mug on the X rack").
fn attribute_of(said: &str) -> &str {
    said.strip_prefix("place the mug on the ")
        .and_then(|s| s.strip_suffix(" rack"))
        .unwrap_or(said)
}

/// Whether physics could hang the trial's mug on the hook it names (on any
/// hook for "any hook"): a combination no demo exists for is not asked.
fn feasible(demos: &Demos, t: &Trial, hooks: usize) -> bool {
    let has = |h: usize| {
        demos
            .poses
            .get(&(t.mug.clone(), t.rack.clone(), h))
            .is_some_and(|v| !v.is_empty())
    };
    match t.hook {
        Some(h) => has(h),
        None => (0..hooks).any(has),
    }
}

/// Refuses a rack-general model trained on a rack this evaluation holds out
/// (or on one of the paper's test racks); else says what it was trained on.
fn rack_provenance(weights: &Path, held_out: &[&Rack]) -> Result<String> {
    let path = weights.join(CONFIG_FILE);
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let cfg: Value = serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let Some(trained) = cfg["notes"]["train_rack_digests"].as_object() else {
        bail!(
            "{}: no train_rack_digests in the notes; retrain with `lhgd train`",
            path.display()
        );
    };
    let digests: HashSet<&str> = trained.values().filter_map(|v| v.as_str()).collect();
    for r in held_out {
        if trained.contains_key(&r.meta.id) || digests.contains(crate::train::rack_digest(r).as_str()) {
            bail!(
                "{}: the model was trained on rack `{}`, which this evaluation holds out; retrain it \
                 on `lhgd dataset --racks family` (training racks only)",
                path.display(),
                r.meta.id
            );
        }
    }
    Ok(format!(
        "`{}`: rack-general (hook-conditioned), trained on {} training racks of the family, none of the {} racks it is tested on here",
        weights.display(),
        trained.len(),
        held_out.len()
    ))
}

/// The sentence naming `label`, as a case of an experiment.
fn text(label: &str, hook: Option<usize>) -> Case {
    let s = sentence(label);
    (Instruction::Text(s.clone()), s, hook)
}

/// "arbitrary" on any rack (Table I).
fn arbitrary(_: &Rack) -> Vec<Case> {
    vec![text(ARBITRARY, None)]
}

/// Each hook of the rack named in turn.
fn each_hook(r: &Rack) -> Vec<Case> {
    r.hooks
        .iter()
        .enumerate()
        .map(|(h, hk)| text(&hk.label, Some(h)))
        .collect()
}

impl Bench<'_> {
    /// The trials of `sentences` over `mugs` × `racks`, `--trials` each, every
    /// one with its own seed (from `--seed`, `base` and its position).
    fn trials_for(
        &self,
        mugs: &[&Mug],
        racks: &[&Rack],
        sentences: &Sentences<'_>,
        base: u64,
        setting: Setting,
    ) -> Vec<Trial> {
        self.trials_n(mugs, racks, sentences, base, setting, self.o.trials())
    }

    /// [`Bench::trials_for`] with `n` trials per combination.
    fn trials_n(
        &self,
        mugs: &[&Mug],
        racks: &[&Rack],
        sentences: &Sentences<'_>,
        base: u64,
        setting: Setting,
        n: usize,
    ) -> Vec<Trial> {
        let o = self.o;
        let mut v = Vec::new();
        for (mi, m) in mugs.iter().enumerate() {
            for (ri, r) in racks.iter().enumerate() {
                for (si, (instruction, said, hook)) in sentences(r).into_iter().enumerate() {
                    for i in 0..n {
                        v.push(Trial {
                            mug: m.meta.id.clone(),
                            rack: r.meta.id.clone(),
                            instruction: instruction.clone(),
                            said: said.clone(),
                            hook,
                            seed: o.seed * 1_000_003
                                + base
                                + ((mi * 97 + ri) * 31 + si) as u64 * 1000
                                + i as u64,
                            setting,
                        });
                    }
                }
            }
        }
        v
    }

    /// Runs `trials` on `p` and summarises them as one row.
    fn run(&self, p: &Pipeline, trials: &[Trial], what: &str) -> Row {
        self.run_k(p, trials, what, self.o.k)
    }

    /// [`Bench::run`] with K = `k` candidates per plan.
    fn run_k(&self, p: &Pipeline, trials: &[Trial], what: &str, k: usize) -> Row {
        summarise(what, &run_trials(p, &self.judges, &self.demos, trials, k, what))
    }

    fn settings(&self) -> Result<Section> {
        let mut body = String::new();
        let p8 = load(
            &self.o.assets,
            &self.o.models.join("lhgd"),
            GdcParams {
                proposals: 8,
                ..self.gdc.clone()
            },
        )?;
        let s = |cloud, given, mesh| Setting { cloud, given, mesh };
        // (setting, P = 8 proposals, seed base). The imported-mesh and the
        // daemon-K rows share the primary row's seeds: the same scenes and
        // clouds, only the collision model or the number of candidates differs.
        let daemon_k = self.o.daemon_k();
        let k_row_note = if daemon_k != self.o.k {
            format!(
                " The *K = {daemon_k} (the daemon's default)* row runs the primary row's trials (same seeds, scenes and clouds) with the number of candidates a daemon returns unless asked otherwise; every other row uses this run's `--k` (K = {}).",
                self.o.k
            )
        } else {
            String::new()
        };
        let settings = [
            (USER, false, 10),
            (s(Cloud::SingleView, Given::True, MeshGiven::Imported), false, 10),
            (
                s(Cloud::SingleView, Given::Estimated, MeshGiven::Unknown),
                false,
                11,
            ),
            (
                s(Cloud::SingleView, Given::Perturbed, MeshGiven::Unknown),
                false,
                12,
            ),
            (USER, true, 13),
            (s(Cloud::Full, Given::True, MeshGiven::Unknown), false, 14),
            (s(Cloud::Full, Given::True, MeshGiven::Exact), false, 15),
        ];
        let mut js = Vec::new();
        body += &format!(
            "## The user's setting first — unknown mug, one camera view (each hook named, LHGD Dataset 2)\n\nThe first row of each block is the primary number: what a user with their own mug (no mesh) and one depth camera gets. *Privileged* rows are given what a user does not have (the whole surface, or the mug's exact mesh). Every verdict judges ΔT ∘ T_true; success uses the independent mesh judge; *drop* = the top answer released in rapier (run on every top answer) still hangs on the named hook after 2 s; *settle* = how far it moved while settling; SR_nt = one raw sample (the paper's definition), top-1 raw = the best-ranked of K raw samples; *handle in view* = the trials whose cloud shows the handle (≥ 10 points on the free part of its tube, from the true geometry: `judge::handle_seen`), and SR_total among those and among the others — a camera behind the mug shows no handle to thread. The *mesh imported from an awkward file* row runs the primary row's trials (same seeds, scenes and clouds) with a mesh of the mug as a user would have it — written in millimetres or centimetres, y-up or turned anywhere, as STL or OBJ, some with an open rim (`lab::awkward`) — and brought back by `lhgd mug import`'s code: GDC checks collisions with that mesh; the judge still judges the real mug.{k_row_note} Intervals: Wilson 95 % over distinct (mug, rack, instruction) combinations.\n\n"
        );
        for (split, mugs) in [
            ("unseen instances", &self.unseen),
            ("out-of-family mugs", &self.ood),
        ] {
            let mut rows = Vec::new();
            let mut flag_rows = Vec::new();
            let mut unseen_rows = Vec::new();
            // The primary row again with the daemon's default K, right after it.
            let with_k = settings
                .iter()
                .enumerate()
                .flat_map(|(i, &(setting, proposals, base))| {
                    let again =
                        (i == 0 && daemon_k != self.o.k).then_some((setting, proposals, base, daemon_k));
                    std::iter::once((setting, proposals, base, self.o.k)).chain(again)
                });
            for (i, (setting, proposals, base, k)) in with_k.enumerate() {
                let t = self.trials_for(mugs, &self.racks, &each_hook, base, setting);
                let mut label = setting.label();
                if proposals {
                    label += ", P = 8 GDC proposals";
                }
                let k_said = if k != self.o.k {
                    format!(", K = {k} (the daemon's default)")
                } else {
                    String::new()
                };
                label += &k_said;
                if i == 0 {
                    label = format!("**{label} (primary)**");
                }
                let what = format!("{split}: {}{k_said}", setting.label());
                let r = self.run_k(if proposals { &p8 } else { &self.lhgd }, &t, &what, k);
                rows.push(vec![
                    label,
                    pct_ci(&r),
                    pct(r.drop),
                    if r.settle_mm.is_finite() && r.drop > 0.0 {
                        format!("{:.1}", r.settle_mm)
                    } else {
                        "–".into()
                    },
                    pct(r.sr_nt),
                    pct(r.nt_top),
                    if r.sr_total > 0.0 {
                        format!("{:.2}", r.t_avg)
                    } else {
                        "–".into()
                    },
                    pct(r.rejected),
                    pct(r.handle_seen),
                    format!("{} / {}", pct_or_dash(r.sr_seen), pct_or_dash(r.sr_hidden)),
                    format!("{:.0}", r.ms),
                ]);
                flag_rows.push(vec![
                    rows.last().expect("pushed above")[0].clone(),
                    Confusion::cell(r.flag_raw.deep),
                    Confusion::cell(r.flag_raw.clear),
                    Confusion::cell(r.flag_top.deep),
                    Confusion::cell(r.flag_top.clear),
                ]);
                if setting.mesh == MeshGiven::Unknown {
                    unseen_rows.push(vec![
                        rows.last().expect("pushed above")[0].clone(),
                        Confusion::cell(r.said_hidden),
                        Confusion::cell(r.unsaid_seen),
                        pct_or_dash(r.sr_unsaid),
                    ]);
                }
                let mut j = row_json(&r);
                j["split"] = json!(split);
                j["k"] = json!(k);
                js.push(j);
            }
            body += &format!(
                "### {split} ({} mugs × {} racks × each hook)\n\n",
                mugs.len(),
                self.racks.len()
            );
            body += &import_summary(&self.imports, mugs);
            body += &md_table(
                &[
                    "setting",
                    "SR_total [95 %]",
                    "drop",
                    "settle mm",
                    "SR_nt (1 sample)",
                    "top-1 raw",
                    "T_avg",
                    "refused",
                    "handle in view",
                    "SR_total: handle seen / hidden",
                    "ms per plan",
                ],
                &rows,
            );
            body += &format!(
                "\nThe collision model's overlap flag against the judge ({split}): of the poses that truly penetrate the rack by more than 1 mm, how many it flags; of those truly clear of it by 1 mm or more, how many it keeps free (within 1 mm of contact either verdict is defensible with a 1 mm sensor). An unknown mug is checked with its completed model (`engine::completion`), a known one with its exact solid.\n\n"
            );
            body += &md_table(
                &[
                    "setting",
                    "one raw sample > 1 mm deep: flagged",
                    "one raw sample clear: kept free",
                    "top answer > 1 mm deep: flagged",
                    "top answer clear: kept free",
                ],
                &flag_rows,
            );
            body += &format!(
                "\nThe answer's *handle not seen* flag (`GoalAnswer::handle_seen`, the wire's `HANDLE_NOT_SEEN`) against the truth (`judge::handle_seen`), unknown-mug rows ({split}): of the answered trials whose cloud truly hides the handle, how many answers say so; of those that show it, how many do not; and SR_total of the answers that do not say it — what a user who takes another view when told gets first time.\n\n"
            );
            body += &md_table(
                &[
                    "setting",
                    "handle truly hidden: flagged",
                    "handle truly in view: not flagged",
                    "SR_total when not flagged",
                ],
                &unseen_rows,
            );
            body += "\n";
        }
        Ok(Section {
            markdown: body,
            json: js,
        })
    }

    fn table1(&self) -> Result<Section> {
        let mut body = String::new();
        let mut rows = Vec::new();
        let mut js = Vec::new();
        let mut modes = String::new();
        let splits = [
            ("seen", &self.seen),
            ("unseen", &self.unseen),
            ("out of family", &self.ood),
        ];
        for (name, p) in [
            ("LHGD (with language condition)", Some(&self.lhgd)),
            ("regression baseline (TAX-Pose-like)", self.regression.as_ref()),
            ("LHGD (without language condition)", self.nolang.as_ref()),
        ] {
            let Some(p) = p else {
                rows.push(vec![
                    name.to_string(),
                    "not run: no weights in this folder".into(),
                    "".into(),
                    "".into(),
                ]);
                continue;
            };
            let mut cells = vec![name.to_string()];
            for (set, mugs) in splits {
                let t = self.trials_for(mugs, &self.racks, &arbitrary, 1, USER);
                let r = self.run(p, &t, &format!("table1 {name}, {set}"));
                cells.push(format!(
                    "{} ({} nt, {} drop)",
                    pct_ci(&r),
                    pct(r.sr_nt),
                    pct(r.drop)
                ));
                modes += &format!(
                    "- {name}, {set}: {}\n",
                    r.modes
                        .iter()
                        .map(|(k, v)| format!("{k}: {v}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                );
                js.push(row_json(&r));
            }
            rows.push(cells);
        }
        body += "## Table I — multimodal (\"place the mug on the arbitrary rack\", success on either hook; user's setting)\n\nCells: SR_total [Wilson 95 %] (SR_nt of one raw sample, drop test). Paper: TAX-Pose 0 / 0, LHGD without language 90.4 % / 86 %, LHGD with language 85.6 % / 84.8 % (seen / unseen).\n\n";
        body += &md_table(
            &["model", "seen mugs", "unseen instances", "out of family"],
            &rows,
        );
        body += "\nWhere the top answers went (hook index, hanging side), so a collapse onto one mode would show:\n\n";
        body += &modes;
        body += "\n";
        Ok(Section {
            markdown: body,
            json: js,
        })
    }

    fn table2(&self) -> Result<Section> {
        let mut body = String::new();
        let t = self.trials_for(&self.unseen, &self.racks, &each_hook, 2, USER);
        let mut rows = Vec::new();
        let mut js = Vec::new();
        for (name, p, paper) in [
            (
                "LHGD (Dataset 1)",
                self.ds1.as_ref(),
                "29.2 % / 94.0 % / 23.36 / 0.0072",
            ),
            (
                "LHGD (Dataset 2)",
                Some(&self.lhgd),
                "33.6 % / 92.8 % / 22.12 / 0.0094",
            ),
            (
                "regression (Dataset 1)",
                self.regression_ds1.as_ref(),
                "TAX-Pose DS1: 2.8 % / – / 56.84 / 0.0093",
            ),
            (
                "regression (Dataset 2)",
                self.regression.as_ref(),
                "TAX-Pose DS2: 31.2 % / – / 16.94 / 0.0080",
            ),
        ] {
            let Some(p) = p else {
                rows.push(vec![name.into(), "not run: no weights in this folder".into()]);
                continue;
            };
            let r = self.run(p, &t, name);
            rows.push(vec![
                name.into(),
                pct(r.sr_nt),
                pct(r.nt_top),
                pct_ci(&r),
                pct(r.drop),
                format!("{:.2}", r.eps_r),
                format!("{:.4}", r.eps_t),
                paper.to_string(),
            ]);
            js.push(row_json(&r));
        }
        body += "## Table II — single mode (the instruction names one hook; success only on it; unseen instances, user's setting)\n\nThe paper reduces the rack to one hook; here the rack keeps both and the instruction selects one. Paper column: SR_nt / SR_total / ε_R / ε_t.\n\n";
        body += &md_table(
            &[
                "model",
                "SR_nt (1 sample)",
                "top-1 raw",
                "SR_total [95 %]",
                "drop",
                "ε_R (°)",
                "ε_t (m)",
                "paper",
            ],
            &rows,
        );
        body += "\n";
        Ok(Section {
            markdown: body,
            json: js,
        })
    }

    fn table3(&self) -> Result<Section> {
        let mut body = String::new();
        let height = self.library.rack("rack_height")?;
        let mut rows = Vec::new();
        let mut js = Vec::new();
        let paper = ["99.2 % / 5.85 / 51.6 %", "97.6 % / 3.19 / 60.8 %"];
        let mut cases: Vec<(Case, &str)> = Vec::new();
        for (label, pap) in ["higher", "lower"].into_iter().zip(paper) {
            let hook = height.hook_index(label);
            cases.push((text(label, hook), pap));
        }
        // The parser bypassed: the embedding itself must steer the network.
        for label in ["higher", "lower"] {
            let e = self
                .lhgd
                .table
                .get(label)
                .with_context(|| format!("the language table has no `{label}`"))?
                .to_vec();
            cases.push((
                (
                    Instruction::Embedding(e),
                    format!("embedding of \"{}\" sent raw (parser bypassed)", sentence(label)),
                    height.hook_index(label),
                ),
                "–",
            ));
        }
        for (i, (case, pap)) in cases.into_iter().enumerate() {
            let said = case.1.clone();
            let t = self.trials_for(
                &self.unseen,
                &[height],
                &|_| vec![case.clone()],
                3 + 10 * i as u64,
                USER,
            );
            let r = self.run(&self.lhgd, &t, &said);
            rows.push(vec![
                said,
                pct_ci(&r),
                format!("{:.2}", r.t_avg),
                pct(r.sr_nt),
                pct(r.right_hook),
                pct(r.drop),
                pap.into(),
            ]);
            js.push(row_json(&r));
        }
        let red = "place the mug on the red rack";
        let t = self.trials_for(
            &self.unseen,
            &[height],
            &|_| vec![(Instruction::Text(red.into()), red.into(), None)],
            4,
            USER,
        );
        let r = self.run(&self.lhgd, &t, "red rack");
        rows.push(vec![
            red.into(),
            "rejected".into(),
            "/".into(),
            "/".into(),
            format!("rejected in {}", pct(r.rejected)),
            "/".into(),
            "0 % / / / 0 %".into(),
        ]);
        js.push(row_json(&r));
        body += "## Table III — language sensitivity (higher/lower rack; unseen instances, user's setting)\n\nThe wrong instruction is refused with `UngroundedInstruction` (and the list of valid instructions) instead of producing a pose. The two *embedding* rows send the sentence's embedding as `Instruction::Embedding`, bypassing the parser: the network itself follows the language condition. Paper column: SR_total / T_avg / SR_nt.\n\n";
        body += &md_table(
            &[
                "instruction",
                "SR_total [95 %]",
                "T_avg",
                "SR_nt (1 sample)",
                "right hook",
                "drop",
                "paper",
            ],
            &rows,
        );
        body += "\n";
        Ok(Section {
            markdown: body,
            json: js,
        })
    }

    fn fig9(&self) -> Result<Section> {
        let mut body = String::new();
        let t_cs = [1usize, 2, 3, 6, 10];
        let t = self.trials_for(&self.fig9_mugs, &self.racks, &each_hook, 5, USER);
        let mut js = Vec::new();
        let mut sr = Vec::new();
        let mut iters = Vec::new();
        let mut rows = Vec::new();
        for &t_c in &t_cs {
            let p = load(
                &self.o.assets,
                &self.o.models.join("lhgd"),
                GdcParams {
                    t_c,
                    ..self.gdc.clone()
                },
            )?;
            let r = self.run(&p, &t, &format!("fig9 t_c={t_c}"));
            sr.push((t_c as f64, r.sr_total * 100.0));
            iters.push((t_c as f64, r.t_avg));
            rows.push(vec![
                t_c.to_string(),
                pct_ci(&r),
                format!("{:.2}", r.t_avg),
                pct(r.drop),
            ]);
            js.push(row_json(&r));
        }
        let path = self.o.out.join("fig9.png");
        let a = Chart {
            title: "Fig. 9a: success vs correction timestep (unseen, user's setting)".into(),
            x_label: "t_c".into(),
            y_label: "SR_total %".into(),
            log_y: false,
            series: vec![Series {
                name: "SR_total".into(),
                colour: [200, 60, 40],
                points: sr,
            }],
        }
        .render(640, 360)?;
        let b = Chart {
            title: "Fig. 9b: GDC iterations vs correction timestep".into(),
            x_label: "t_c".into(),
            y_label: "T_avg".into(),
            log_y: false,
            series: vec![Series {
                name: "T_avg".into(),
                colour: [40, 90, 200],
                points: iters,
            }],
        }
        .render(640, 360)?;
        let mut img = image::RgbImage::new(1280, 360);
        image::imageops::replace(&mut img, &a, 0, 0);
        image::imageops::replace(&mut img, &b, 640, 0);
        img.save(&path)
            .with_context(|| format!("writing {}", path.display()))?;
        body += &format!(
            "## Fig. 9 — correction timestep t_c ({} unseen instances, each hook named, user's setting)\n\nThe paper finds t_c = 1 and 2 best, with fewer iterations at 1.\n\n",
            self.fig9_mugs.len()
        );
        body += &md_table(&["t_c", "SR_total [95 %]", "T_avg", "drop"], &rows);
        body += "\n![Fig. 9](@FIG9@)\n\n";
        Ok(Section {
            markdown: body,
            json: js,
        })
    }

    /// The fast mode (issue #15): the primary row's trials (same seeds,
    /// scenes and clouds) with fewer, respaced reverse-diffusion steps,
    /// paired against the trained T.
    /// Issue #18: racks never trained on, hooks named by what they look like.
    fn racks(&self) -> Result<Section> {
        let Some(rb) = &self.rack_general else {
            return Ok(Section {
                markdown: "## Your own rack — racks never trained on (issue #18)\n\nNot run: no rack-general model (`lhgd_racks/`) in the models folder.\n\n".into(),
                json: Vec::new(),
            });
        };
        // A fifth of the paper tables' trials per combination: the family's
        // racks have up to four hooks and a dozen phrasings each.
        let n = self.o.trials().div_ceil(5);
        let unseen: Vec<&Rack> = rb.unseen.iter().collect();
        let ood: Vec<&Rack> = rb.ood.iter().collect();
        let feasible_of = |trials: Vec<Trial>, racks: &[&Rack]| -> (Vec<Trial>, usize) {
            let before = trials.len();
            let kept: Vec<Trial> = trials
                .into_iter()
                .filter(|t| {
                    let hooks = racks
                        .iter()
                        .find(|r| r.meta.id == t.rack)
                        .map_or(0, |r| r.hooks.len());
                    feasible(&rb.demos, t, hooks)
                })
                .collect();
            let skipped = before - kept.len();
            (kept, skipped)
        };
        let mut rows = Vec::new();
        let mut js = Vec::new();
        let mut per_attribute: BTreeMap<String, (usize, usize, usize)> = BTreeMap::new();
        // Per held-out rack: (trials, successes, drop-test hangs).
        let mut per_rack: BTreeMap<String, (usize, usize, usize)> = BTreeMap::new();
        let mut run = |name: &str,
                       p: &Pipeline,
                       racks: &[&Rack],
                       base: u64,
                       tally: bool,
                       setting: Setting,
                       k: usize| {
            let (trials, skipped) = feasible_of(
                self.trials_n(&self.unseen, racks, &attribute_cases, base, setting, n),
                racks,
            );
            let outcomes = run_trials(p, &rb.judges, &rb.demos, &trials, k, name);
            if tally {
                for (t, x) in trials.iter().zip(&outcomes) {
                    if t.hook.is_none() {
                        continue;
                    }
                    let e = per_attribute
                        .entry(attribute_of(&t.said).to_string())
                        .or_default();
                    e.0 += 1;
                    e.1 += x.right_hook as usize;
                    e.2 += x.total as usize;
                }
                for (t, x) in trials.iter().zip(&outcomes) {
                    let e = per_rack.entry(t.rack.clone()).or_default();
                    e.0 += 1;
                    e.1 += x.total as usize;
                    e.2 += x.drop as usize;
                }
            }
            let r = summarise(name, &outcomes);
            rows.push(vec![
                name.to_string(),
                r.n.to_string(),
                skipped.to_string(),
                pct_ci(&r),
                pct(r.drop),
                pct(r.right_hook),
                pct(r.sr_nt),
                pct(r.rejected),
                pct(r.handle_seen),
                format!("{} / {}", pct_or_dash(r.sr_seen), pct_or_dash(r.sr_hidden)),
            ]);
            let mut j = row_json(&r);
            j["skipped_infeasible"] = json!(skipped);
            j["k"] = json!(k);
            js.push(j);
            trials.into_iter().zip(outcomes).collect::<Vec<_>>()
        };
        let k = self.o.k;
        let user_unseen = run(
            "unseen racks of the family, rack-general model",
            &rb.model,
            &unseen,
            80,
            true,
            USER,
            k,
        );
        let user_ood = run(
            "out-of-family racks, rack-general model",
            &rb.model,
            &ood,
            81,
            true,
            USER,
            k,
        );
        // The same trials (seeds, scenes, clouds) with what a user lacks: the
        // mug's exact mesh for GDC. The gap to the first row is what the
        // unknown mug's completed model costs on these racks.
        let known = Setting {
            mesh: MeshGiven::Exact,
            ..USER
        };
        let known_unseen = run(
            "unseen racks of the family, rack-general model, known mesh (privileged)",
            &rb.model,
            &unseen,
            80,
            false,
            known,
            k,
        );
        let daemon_k = self.o.daemon_k();
        if daemon_k != k {
            run(
                &format!(
                    "unseen racks of the family, rack-general model, K = {daemon_k} (the daemon's default)"
                ),
                &rb.model,
                &unseen,
                80,
                false,
                USER,
                daemon_k,
            );
        }
        run(
            "the paper's five racks, rack-general model",
            &rb.model,
            &self.racks,
            82,
            false,
            USER,
            k,
        );
        run(
            "the paper's five racks, rack-specific model (`lhgd`)",
            &self.lhgd,
            &self.racks,
            82,
            false,
            USER,
            k,
        );
        let k_note = if daemon_k != k {
            format!(
                "; the *K = {daemon_k}* row runs them again with the daemon's default number of candidates (the other rows use K = {k}, this run's `--k`)"
            )
        } else {
            String::new()
        };
        let mut body = String::from(
            "## Your own rack — racks never trained on, hooks named by what they look like (issue #18)\n\n",
        );
        body += &format!(
            "The rack-general model (`lhgd_racks/`, conditioned on the grounded hook and working in its frame) on held-out racks: {} unseen instances of the rack family and {} out-of-family racks, never trained on, and the paper's five racks, which it never trained on either. Every instruction is a phrasing grounding lists as valid for that rack (\"the top hook\", \"the leftmost hook\", \"the second hook\", \"the tilted hook\" …, and \"any hook\"), so each hook is named by what it looks like; unseen mugs, the user's setting (unknown mug, one camera view + 1 mm noise, pose given), {n} trial(s) per (mug, rack, instruction), ΔT ∘ T_true judged by the mesh judge and the drop test. A combination physics cannot hang (a 55 mm mug on an 8 cm hook: no demo kept) is not asked (*skipped*). The *known mesh (privileged)* row runs the first row's trials (same seeds, scenes and clouds) with the mug's exact mesh for GDC, so the gap between the two is what the unknown mug's completed model costs{k_note}. The last row is the paper's rack-specific model on the same trials of its own racks. *Right hook* = the top answer's handle is nearest the hook the instruction names; *handle in view* = the trials whose cloud shows the handle (as in the settings table), and SR_total among those and among the others.\n\n",
            unseen.len(),
            ood.len(),
        );
        body += &md_table(
            &[
                "racks, model",
                "trials",
                "skipped",
                "SR_total [95 %]",
                "drop",
                "right hook",
                "SR_nt",
                "rejected",
                "handle in view",
                "SR_total: handle seen / hidden",
            ],
            &rows,
        );
        body += "\nPer attribute (held-out racks of both kinds; the word the instruction used → how often the top answer went to the hook it names, and SR_total):\n\n";
        let attr_rows: Vec<Vec<String>> = per_attribute
            .iter()
            .map(|(w, &(n, right, ok))| vec![w.clone(), n.to_string(), pct_of(right, n), pct_of(ok, n)])
            .collect();
        body += &md_table(&["attribute", "trials", "right hook", "SR_total"], &attr_rows);
        body += "\nPer tilt of the hook the instruction names (\"any hook\" trials left out; tilt up from level, the family spans 0–35°). The known-mesh column runs the same trials of the unseen racks with the mug's exact mesh for GDC (privileged): where the two differ, the unknown mug's completed model is what fails; where both are low, the network.\n\n";
        let tilt_rows = per_tilt_rows(&rb.unseen, &rb.ood, &user_unseen, &user_ood, &known_unseen);
        body += &md_table(
            &[
                "tilt of the named hook",
                "trials",
                "SR_total",
                "drop",
                "SR_nt",
                "unseen racks: SR_total, unknown mug / known mesh",
            ],
            &tilt_rows,
        );
        body += "\nPer held-out rack (its mount, then per hook: length, tilt, rod radius or bar in mm, `J` a J tip, `c` curved up):\n\n";
        let rack_rows: Vec<Vec<String>> = rb
            .unseen
            .iter()
            .chain(&rb.ood)
            .map(|r| {
                let (n, ok, hangs) = per_rack.get(&r.meta.id).copied().unwrap_or_default();
                let what = r.meta.params.as_ref().map_or(String::new(), |p| {
                    let hooks: Vec<String> = p
                        .hooks
                        .iter()
                        .map(|h| {
                            let rod = match h.section {
                                lhgd_engine::scene::rack::Section::Round { radius } => {
                                    format!("r{:.1}", radius * 1e3)
                                }
                                lhgd_engine::scene::rack::Section::Rect { width, thickness } => {
                                    format!("{:.0}x{:.0}", width * 1e3, thickness * 1e3)
                                }
                            };
                            let shape = if h.tip_deg > 0.0 {
                                " J"
                            } else if h.bend_deg > 0.0 {
                                " c"
                            } else {
                                ""
                            };
                            format!("{:.0} cm {:.0}° {rod}{shape}", h.length * 100.0, h.tilt_deg)
                        })
                        .collect();
                    format!("{:?}: {}", p.mount, hooks.join("; "))
                });
                vec![
                    r.meta.id.clone(),
                    what,
                    n.to_string(),
                    pct_of(ok, n),
                    pct_of(hangs, n),
                ]
            })
            .collect();
        body += &md_table(&["rack", "hooks", "trials", "SR_total", "drop"], &rack_rows);
        body += "\n";
        js.push(json!({
            "per_rack": per_rack
                .iter()
                .map(|(r, &(n, ok, hangs))| (r.clone(), json!({"trials": n, "success": ok, "drop": hangs})))
                .collect::<serde_json::Map<_, _>>(),
            "per_attribute": per_attribute
                .iter()
                .map(|(w, &(n, right, ok))| (w.clone(), json!({"trials": n, "right_hook": right, "success": ok})))
                .collect::<serde_json::Map<_, _>>()
        }));
        Ok(Section {
            markdown: body,
            json: js,
        })
    }

    fn steps(&self) -> Result<Section> {
        let trained = self.lhgd.sampler.config.scheduler.inference_steps;
        let ts: Vec<usize> = FAST_STEPS
            .iter()
            .copied()
            .filter(|&t| t < trained)
            .take(if self.o.quick { 1 } else { usize::MAX })
            .collect();
        let fast: Vec<(usize, Pipeline)> = ts
            .iter()
            .map(|&t| {
                load_steps(
                    &self.o.assets,
                    &self.o.models.join("lhgd"),
                    self.gdc.clone(),
                    Some(t),
                )
                .map(|p| (t, p))
            })
            .collect::<Result<_>>()?;
        let mut body = format!(
            "## Fast mode — fewer reverse-diffusion steps (primary setting, paired)

The primary row's trials (same seeds, scenes and clouds: unknown mug, one camera view, pose given) with the reverse diffusion respaced from T = {trained} to fewer steps (`diffusion.steps` in the daemon's config; never the default). *Paired Δ* is SR_total at T minus SR_total at T = {trained} over the same trials, with a 95 % interval for paired proportions (Wald, over trials); *lost / gained* count the trials that succeed at one T only. A T is worth offering only if it loses ≤ 1 point (the Δ itself, and its interval says how sure that is). *ms per plan* is this run's time per query (rayon-parallel trials, so comparable within the table only).\n\n"
        );
        let mut js = Vec::new();
        for (split, mugs) in [
            ("unseen instances", &self.unseen),
            ("out-of-family mugs", &self.ood),
        ] {
            // Seed base 10: the primary row's trials.
            let t = self.trials_for(mugs, &self.racks, &each_hook, 10, USER);
            let base = run_trials(
                &self.lhgd,
                &self.judges,
                &self.demos,
                &t,
                self.o.k,
                &format!("fast mode {split}: T = {trained}"),
            );
            let b = summarise(&format!("T = {trained}"), &base);
            let mut rows = vec![vec![
                format!("T = {trained} (as trained)"),
                pct_ci(&b),
                pct(b.drop),
                "–".into(),
                "–".into(),
                format!("{:.0}", b.ms),
                "reference".into(),
            ]];
            let mut j = row_json(&b);
            j["split"] = json!(split);
            j["steps"] = json!(trained);
            js.push(j);
            for (steps, p) in &fast {
                let o = run_trials(
                    p,
                    &self.judges,
                    &self.demos,
                    &t,
                    self.o.k,
                    &format!("fast mode {split}: T = {steps}"),
                );
                let r = summarise(&format!("T = {steps}"), &o);
                let d = Paired::of(&base, &o);
                rows.push(vec![
                    format!("T = {steps}"),
                    pct_ci(&r),
                    pct(r.drop),
                    format!(
                        "{:+.1} [{:+.1}, {:+.1}]",
                        d.delta * 100.0,
                        d.ci.0 * 100.0,
                        d.ci.1 * 100.0
                    ),
                    format!("{} / {}", d.lost, d.gained),
                    format!("{:.0}", r.ms),
                    if d.delta >= -0.01 {
                        "≤ 1 point lost: may be offered".into()
                    } else {
                        "loses > 1 point: not offered".into()
                    },
                ]);
                let mut j = row_json(&r);
                j["split"] = json!(split);
                j["steps"] = json!(steps);
                j["paired_delta"] = json!(d.delta);
                j["paired_ci"] = json!([d.ci.0, d.ci.1]);
                j["lost"] = json!(d.lost);
                j["gained"] = json!(d.gained);
                js.push(j);
            }
            body += &format!(
                "### {split} ({} mugs × {} racks × each hook, {} trials per T)\n\n",
                mugs.len(),
                self.racks.len(),
                t.len()
            );
            body += &md_table(
                &[
                    "steps",
                    "SR_total [95 %]",
                    "drop",
                    "paired Δ, points [95 %]",
                    "lost / gained",
                    "ms per plan",
                    "verdict",
                ],
                &rows,
            );
            body += "\n";
        }
        Ok(Section {
            markdown: body,
            json: js,
        })
    }
}

/// The step counts the fast-mode section tries below the trained T.
const FAST_STEPS: [usize; 2] = [25, 10];

/// SR_total at a fast T against the trained T over the same trials.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Paired {
    /// SR_total(fast) − SR_total(reference).
    delta: f64,
    /// 95 % Wald interval of `delta` for paired proportions.
    ci: (f64, f64),
    /// Trials that succeed at the reference only / at the fast T only.
    lost: usize,
    gained: usize,
}

impl Paired {
    fn of(reference: &[Outcome], fast: &[Outcome]) -> Paired {
        assert_eq!(reference.len(), fast.len(), "paired trials");
        let n = reference.len().max(1) as f64;
        let lost = reference
            .iter()
            .zip(fast)
            .filter(|(r, f)| r.total && !f.total)
            .count();
        let gained = reference
            .iter()
            .zip(fast)
            .filter(|(r, f)| !r.total && f.total)
            .count();
        let (b, c) = (lost as f64, gained as f64);
        let delta = (c - b) / n;
        let se = ((b + c) - (c - b).powi(2) / n).max(0.0).sqrt() / n;
        Paired {
            delta,
            ci: ((delta - 1.96 * se).max(-1.0), (delta + 1.96 * se).min(1.0)),
            lost,
            gained,
        }
    }
}

pub fn run(o: &Args) -> Result<String> {
    if let Some(w) = &o.weights {
        anyhow::bail!(
            "`lhgd eval --weights {}`: --weights is one model's folder in every command; eval compares several models and takes their parent folder as --models",
            w.display()
        );
    }
    // Checks `--out` and creates it, before any work: every file below goes there.
    let md_path = super::out_file(&o.out, "eval", "EVAL.md")?;
    let started = Instant::now();
    let want = |name: &str| o.only.is_empty() || o.only.iter().any(|x| x == name);
    let library = AssetLibrary::load(&o.assets).context("loading assets")?;
    let take = |split: MugSplit, n: usize| -> Vec<&Mug> { library.split(split).take(n).collect() };
    // Seen mugs: a sample of the training split (it holds hundreds).
    let (seen, unseen, ood, racks): (Vec<&Mug>, Vec<&Mug>, Vec<&Mug>, Vec<&Rack>) = if o.quick {
        (
            take(MugSplit::Train, 1),
            take(MugSplit::Unseen, 1),
            take(MugSplit::OutOfFamily, 1),
            vec![library.rack("rack_height")?],
        )
    } else {
        (
            take(MugSplit::Train, 10),
            take(MugSplit::Unseen, usize::MAX),
            take(MugSplit::OutOfFamily, usize::MAX),
            library.racks.iter().collect(),
        )
    };
    if unseen.is_empty() || ood.is_empty() || seen.is_empty() {
        bail!(
            "{}: the evaluation needs training, unseen and out-of-family mugs; regenerate with `lhgd assets`",
            o.assets.display()
        );
    }
    let fig9_mugs: Vec<&Mug> = unseen.iter().take(4).copied().collect();
    let held_out: Vec<&Mug> = unseen.iter().chain(&ood).copied().collect();
    let all: Vec<&Mug> = seen.iter().chain(&held_out).copied().collect();
    let gdc = GdcParams::default();
    let mut models = Vec::new();
    let mut model = |name: &str| -> Result<Option<Pipeline>> {
        let dir = o.models.join(name);
        if !dir.join(CONFIG_FILE).exists() {
            return Ok(None);
        }
        models.push(provenance(&dir, &library, &held_out)?);
        load(&o.assets, &dir, gdc.clone()).map(Some)
    };
    let mut lhgd = model("lhgd")?.with_context(|| format!("{}/lhgd: no model", o.models.display()))?;
    // The imported-mesh row: every held-out mug written in an awkward form
    // and imported back, served as a known mug beside the original.
    let imports = if want("settings") {
        let resolution = if o.quick {
            48
        } else {
            ImportOptions::new("").vhacd_resolution
        };
        let (mugs, records) = import_held_out(&held_out, o.seed, resolution)?;
        for m in mugs {
            lhgd.add_known_mug(m)?;
        }
        records
    } else {
        Vec::new()
    };
    let regression = model("regression")?;
    let ds1 = model("lhgd_ds1")?;
    let regression_ds1 = model("regression_ds1")?;
    let nolang = model("lhgd_nolang")?;
    let rack_general = if want("racks") && o.models.join("lhgd_racks").join(CONFIG_FILE).exists() {
        let dir = o.models.join("lhgd_racks");
        let (unseen_racks, ood_racks) = if o.quick {
            (
                library
                    .load_family(&[RackSplit::Unseen])?
                    .into_iter()
                    .take(1)
                    .collect(),
                Vec::new(),
            )
        } else {
            (
                library.load_family(&[RackSplit::Unseen])?,
                library.load_family(&[RackSplit::OutOfFamily])?,
            )
        };
        let tested: Vec<&Rack> = unseen_racks
            .iter()
            .chain(&ood_racks)
            .chain(racks.iter().copied())
            .collect();
        models.push(provenance(&dir, &library, &held_out)?);
        models.push(rack_provenance(&dir, &tested)?);
        let cfg = PipelineConfig {
            gdc: gdc.clone(),
            racks: tested.iter().map(|r| r.meta.id.clone()).collect(),
            ..PipelineConfig::defaults(o.assets.clone(), dir.clone())
        };
        let model =
            Pipeline::load(cfg, &Device::flex()).with_context(|| format!("loading {}", dir.display()))?;
        eprintln!(
            "physics demos and mesh judges for {} unseen mugs × {} racks …",
            unseen.len(),
            tested.len()
        );
        let demos = Demos::build(&library, &unseen, &tested, o.seed);
        let judges = Judges::build(&unseen, &tested);
        Some(RackBench {
            model,
            unseen: unseen_racks,
            ood: ood_racks,
            demos,
            judges,
        })
    } else {
        None
    };
    eprintln!(
        "physics demos (ground truth of ε_R, ε_t) and mesh judges for {} mugs × {} racks …",
        all.len(),
        racks.len()
    );
    let demos = Demos::build(&library, &all, &racks, o.seed);
    let judges = Judges::build(&all, &racks);

    let bench = Bench {
        o,
        library: &library,
        fig9_mugs,
        seen,
        unseen,
        ood,
        racks,
        gdc,
        lhgd,
        regression,
        ds1,
        regression_ds1,
        nolang,
        demos,
        judges,
        imports,
        rack_general,
    };
    let mut json_out = serde_json::Map::new();
    let mut body = String::new();
    for name in ["settings", "table1", "table2", "table3", "fig9", "racks", "steps"] {
        if !want(name) {
            continue;
        }
        let section = match name {
            "settings" => bench.settings(),
            "table1" => bench.table1(),
            "table2" => bench.table2(),
            "table3" => bench.table3(),
            "fig9" => bench.fig9(),
            "racks" => bench.racks(),
            _ => bench.steps(),
        }?;
        body += &section.markdown;
        json_out.insert(name.into(), Value::Array(section.json));
    }
    let Bench {
        seen,
        unseen,
        ood,
        racks,
        gdc,
        ..
    } = bench;

    let secs = started.elapsed().as_secs_f64();
    let command = format!(
        "lhgd eval{}{} --trials {} --k {} --seed {}",
        if o.quick { " --quick" } else { "" },
        if o.only.is_empty() {
            String::new()
        } else {
            format!(" --only {}", o.only.join(","))
        },
        o.trials(),
        o.k,
        o.seed
    );
    let mut report = format!(
        "# Evaluation — the paper's Tables I–III and Fig. 9, judged as the robot would live them\n\n\
         Written by `{command}` in one run: {} trials in {secs:.0} s on {} threads. Every number is also in `eval.json`; `lhgd eval --quick` runs the same code in seconds and is what `lab/tests/cli.rs` checks. Nothing below the commentary heading is written by the command.\n\n\
         **Protocol.** {} trial(s) per (mug, rack, instruction) combination, K = {}, T = 50 reverse steps, GDC ≤ {} iterations at t_c = {}. Each trial draws a random rack pose and a random true initial mug pose; the cloud comes from the project's one sensor model (`dataset::samples::observe`). The robot applies ΔT to the real mug: every verdict judges ΔT ∘ T_true. Success = the hook threads the handle and the meshes interpenetrate by ≤ 0.5 mm by an independent mesh judge (`lab::judge`: ray-parity containment and mesh distance, not the solver's separating-axis test). ε_R, ε_t = distance of the top answer to the nearest physics demo (Dataset 2, rack frame).\n\n\
         **Mugs.** Seen: {} of the {} training mugs. Held out, never trained on: {} unseen instances of the training family and {} out-of-family mugs. Racks: {}.\n\n\
         **Models** (from each `config.json`):\n\n{}\n\n",
        json_trials(&json_out),
        rayon::current_num_threads(),
        o.trials(),
        o.k,
        gdc.max_iters,
        gdc.t_c,
        seen.len(),
        library.split(MugSplit::Train).count(),
        unseen.len(),
        ood.len(),
        racks
            .iter()
            .map(|r| r.meta.id.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        models
            .iter()
            .map(|m| format!("- {m}"))
            .collect::<Vec<_>>()
            .join("\n"),
    );
    report += &body;
    json_out.insert("elapsed_s".into(), json!(secs));
    json_out.insert("trials_per_combination".into(), json!(o.trials()));
    json_out.insert("k".into(), json!(o.k));
    json_out.insert("models".into(), json!(models));
    std::fs::write(&md_path, report.replace("@FIG9@", "fig9.png"))
        .with_context(|| format!("writing {}", md_path.display()))?;
    std::fs::write(
        o.out.join("eval.json"),
        serde_json::to_string_pretty(&Value::Object(json_out))?,
    )?;
    let mut wrote = md_path.display().to_string();
    if let Some(path) = o.report.as_deref() {
        let commentary =
            kept_commentary(path).unwrap_or_else(|| format!("{COMMENTARY}\n\n(No commentary yet.)\n"));
        std::fs::write(
            path,
            format!("{}{commentary}", report.replace("@FIG9@", &fig9_link(o))),
        )
        .with_context(|| format!("writing {}", path.display()))?;
        wrote += &format!(" and {}", path.display());
    }
    Ok(format!(
        "{}\nwrote {wrote} and eval.json in {secs:.0} s\n",
        report.replace("@FIG9@", "fig9.png")
    ))
}

/// Trials run in all, from the JSON rows.
fn json_trials(j: &serde_json::Map<String, Value>) -> u64 {
    j.values()
        .filter_map(|v| v.as_array())
        .flatten()
        .filter_map(|r| r["trials"].as_u64())
        .sum()
}

/// Fig. 9 as linked from `--report`: relative to that file's folder.
fn fig9_link(o: &Args) -> String {
    let png = o.out.join("fig9.png");
    match o.report.as_deref().and_then(|r| r.parent()) {
        Some(dir) if !dir.as_os_str().is_empty() => {
            png.strip_prefix(dir).unwrap_or(&png).display().to_string()
        }
        _ => png.display().to_string(),
    }
}
