//! `lhgd eval`: the paper's experiments (§VI) over the one engine code path,
//! `Pipeline::plan` — Tables I–III and Fig. 9, plus the physics drop test,
//! multi-proposal GDC and robustness rows — as a markdown report, a JSON
//! file with every number, and PNG plots.
//!
//! A trial: a random rack pose and a random initial mug pose (seeded by the
//! trial), the mug's surface cloud observed there, K candidates planned twice
//! (raw samples = SR_nt, after GDC = SR_total), the top-ranked candidate
//! judged by the success test and, after GDC, by the rapier drop test; ε_R,
//! ε_t to the nearest physics demo of the judged hook(s) in the rack frame.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use burn::prelude::Device;
use indicatif::{ParallelProgressIterator, ProgressBar, ProgressStyle};
use lhgd_engine::gdc::GdcParams;
use lhgd_engine::geometry::{
    Pose, Rot, Vec3, compose, geodesic_deg, inverse, pose, pose_from_array, random_rotation, so3_exp,
};
use lhgd_engine::language::sentence;
use lhgd_engine::pipeline::{GoalQuery, Instruction, Pipeline, PipelineConfig};
use lhgd_engine::scene::success::verdict;
use lhgd_engine::scene::{AssetLibrary, Mug, Rack};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde_json::{Value, json};

use crate::dataset::demos::{DemoParams, Variant, demos_for_pair, pair_rng};
use crate::dataset::samples::{CloudOptions, observe};
use crate::physics::drop_test;
use crate::plot::{Chart, Series};

pub struct Options<'a> {
    pub assets: &'a Path,
    /// Folder with `lhgd/`, `lhgd_ds1/`, `regression/`.
    pub weights: &'a Path,
    pub trials: usize,
    pub k: usize,
    pub seed: u64,
    pub quick: bool,
    /// Experiments to run (`table1,table2,table3,fig9,robustness`); empty = all.
    pub only: Vec<String>,
    pub out: &'a Path,
}

/// How the observation of a trial deviates from the simulator's truth.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Observation {
    /// The true initial mug pose is given (the paper's simulator).
    TruePose,
    /// The given pose is off by ±5° and ±5 mm.
    Perturbed,
    /// No pose given: estimated from the cloud.
    Withheld,
    /// 1 mm Gaussian sensor noise and only the half of the mug facing a random view.
    NoisyPartial,
}

/// The instructions of a rack (with the hook each must reach) for one experiment.
type Sentences<'a> = dyn Fn(&Rack, usize) -> Vec<(String, Option<usize>)> + 'a;

#[derive(Debug, Clone)]
struct Trial {
    mug: String,
    rack: String,
    instruction: String,
    /// The hook that must be chosen; `None` = either.
    hook: Option<usize>,
    seed: u64,
    observation: Observation,
}

#[derive(Debug, Clone, Default)]
struct Outcome {
    rejected: bool,
    nt: bool,
    total: bool,
    drop: bool,
    right_hook: bool,
    iterations: f64,
    eps_r: f64,
    eps_t: f64,
    ms: f64,
}

/// The mean of each metric over trials, as a table row.
#[derive(Debug, Clone, Default)]
struct Row {
    label: String,
    n: usize,
    sr_nt: f64,
    sr_total: f64,
    drop: f64,
    right_hook: f64,
    t_avg: f64,
    eps_r: f64,
    eps_t: f64,
    rejected: f64,
    ms: f64,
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
    Row {
        label: label.into(),
        n,
        sr_nt: frac(&|x| x.nt),
        sr_total: frac(&|x| x.total),
        drop: frac(&|x| x.drop),
        right_hook: frac(&|x| x.right_hook),
        t_avg: succ.iter().map(|x| x.iterations).sum::<f64>() / succ.len().max(1) as f64,
        eps_r: mean(&|x| x.eps_r),
        eps_t: mean(&|x| x.eps_t),
        rejected: frac(&|x| x.rejected),
        ms: mean(&|x| x.ms),
    }
}

fn row_json(r: &Row) -> Value {
    json!({"label": r.label, "trials": r.n, "sr_nt": r.sr_nt, "sr_total": r.sr_total, "drop_test": r.drop,
           "right_hook": r.right_hook, "t_avg": r.t_avg, "eps_r_deg": r.eps_r, "eps_t_m": r.eps_t,
           "rejected": r.rejected, "latency_ms": r.ms})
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
        let poses = pairs
            .par_iter()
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

fn run_trial(p: &Pipeline, demos: &Demos, t: &Trial, k: usize) -> Outcome {
    let assets = &p.assets;
    let (Ok(mug), Ok(rack)) = (assets.mug(&t.mug), assets.rack(&t.rack)) else {
        return Outcome {
            rejected: true,
            ..Outcome::default()
        };
    };
    let mut rng = ChaCha8Rng::seed_from_u64(t.seed);
    let rack_pose = pose(
        Rot::from_rotation_z(rng.random_range(-3.1..3.1)),
        Vec3::new(rng.random_range(0.4..0.8), rng.random_range(-0.3..0.3), 0.0),
    );
    let mug_pose = pose(
        random_rotation(&mut rng),
        Vec3::new(
            rng.random_range(0.2..0.4),
            rng.random_range(-0.4..-0.2),
            rng.random_range(0.05..0.25),
        ),
    );
    // The dataset's own sensor model, so the robustness row tests what the
    // dataset options (`lhgd dataset --noise-std --partial-view`) would train for.
    let view = CloudOptions {
        noise_std: if t.observation == Observation::NoisyPartial {
            0.001
        } else {
            0.0
        },
        partial_view: t.observation == Observation::NoisyPartial,
        ..CloudOptions::default()
    };
    let cloud: Vec<Vec3> = observe(mug, &mug_pose, &view, &mut rng)
        .into_iter()
        .map(Vec3::from_array)
        .collect();
    let given = match t.observation {
        Observation::TruePose => Some(mug_pose),
        Observation::Perturbed => {
            let axis = lhgd_engine::geometry::random_unit_vector(&mut rng);
            let shift = lhgd_engine::geometry::random_unit_vector(&mut rng) * 0.005;
            let turn = pose(so3_exp(axis * 5f32.to_radians()), Vec3::ZERO);
            let off = compose(&mug_pose, &turn);
            Some(pose(off.rotation, off.translation + shift))
        }
        Observation::Withheld => None,
        Observation::NoisyPartial => Some(mug_pose),
    };
    let q = GoalQuery {
        rack: t.rack.clone(),
        rack_pose,
        mug_pose: given,
        known_mug: Some(t.mug.clone()),
        instruction: Instruction::Text(t.instruction.clone()),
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
            rejected: true,
            ms,
            ..Outcome::default()
        };
    };
    let judge = |goal: &Pose| {
        let v = verdict(mug, goal, rack, &rack_pose);
        v.success && t.hook.is_none_or(|h| v.hook == Some(h))
    };
    let best = full.candidates[0];
    let hooks: Vec<usize> = match t.hook {
        Some(h) => vec![h],
        None => (0..rack.hooks.len()).collect(),
    };
    let in_rack = compose(&inverse(&rack_pose), &best.goal);
    let (eps_r, eps_t) = demos
        .error(&t.mug, &t.rack, &hooks, &in_rack)
        .unwrap_or((f64::NAN, f64::NAN));
    let total = judge(&best.goal);
    let drop = total && {
        let d = drop_test(mug, &best.goal, rack, &rack_pose);
        d.hangs && t.hook.is_none_or(|h| d.hook == Some(h))
    };
    Outcome {
        rejected: false,
        nt: judge(&raw.candidates[0].goal),
        total,
        drop,
        right_hook: t.hook.is_none_or(|h| best.hook == h),
        iterations: best.iterations as f64,
        eps_r,
        eps_t,
        ms,
    }
}

fn load(assets: &Path, weights: &Path, gdc: GdcParams) -> Result<Pipeline> {
    let cfg = PipelineConfig {
        gdc,
        ..PipelineConfig::defaults(assets.to_path_buf(), weights.to_path_buf())
    };
    Pipeline::load(cfg, &Device::flex()).with_context(|| format!("loading {}", weights.display()))
}

fn run_trials(p: &Pipeline, demos: &Demos, trials: &[Trial], k: usize, what: &str) -> Vec<Outcome> {
    let bar = ProgressBar::new(trials.len() as u64).with_style(
        ProgressStyle::with_template("{msg:>28} [{bar:30}] {pos}/{len} {elapsed}<{eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    let out = trials
        .par_iter()
        .progress_with(bar.clone())
        .map(|t| run_trial(p, demos, t, k))
        .collect();
    bar.finish();
    out
}

fn pct(v: f64) -> String {
    format!("{:.1} %", v * 100.0)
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

pub fn run(o: &Options<'_>) -> Result<String> {
    let started = Instant::now();
    let want = |name: &str| o.only.is_empty() || o.only.iter().any(|x| x == name);
    let library = AssetLibrary::load(o.assets).context("loading assets")?;
    let seen: Vec<&Mug> = library
        .mugs
        .iter()
        .filter(|m| m.meta.id.starts_with("mug_train"))
        .collect();
    let unseen: Vec<&Mug> = library
        .mugs
        .iter()
        .filter(|m| m.meta.id.starts_with("mug_unseen"))
        .collect();
    let (seen, unseen, racks): (Vec<&Mug>, Vec<&Mug>, Vec<&Rack>) = if o.quick {
        (
            seen[..1].to_vec(),
            unseen[..1].to_vec(),
            vec![library.rack("rack_height")?],
        )
    } else {
        (seen, unseen, library.racks.iter().collect())
    };
    let all: Vec<&Mug> = seen.iter().chain(&unseen).copied().collect();
    eprintln!(
        "physics demos (ground truth of ε_R, ε_t) for {} mugs × {} racks …",
        all.len(),
        racks.len()
    );
    let demos = Demos::build(&library, &all, &racks, o.seed);
    let gdc = GdcParams::default();
    let lhgd = load(o.assets, &o.weights.join("lhgd"), gdc.clone())?;
    let mut report = format!(
        "# Evaluation (`lhgd eval{}`)\n\nThe data differ from the paper's: procedural mugs and racks with rapier physics here, ShapeNet mugs in Robosuite there. {} trial(s) per combination, K = {}, T = 50 reverse steps, GDC ≤ {} iterations at t_c = {}, seed {}. Each trial draws a random rack pose and a random initial mug pose; success = the hook threads the handle and no overlap beyond 0.5 mm; *drop* = the top goal still hangs after 2 s released in rapier. SR_nt judges the top-ranked raw sample (K samples scored by C_GDC, no correction), SR_total the top candidate after GDC; T_avg = mean GDC iterations of the successful trials; ε_R, ε_t = distance of the top candidate to the nearest physics demo (Dataset 2, rack frame).\n\n",
        if o.quick { " --quick" } else { "" },
        o.trials,
        o.k,
        gdc.max_iters,
        gdc.t_c,
        o.seed
    );
    let mut json_out = serde_json::Map::new();
    let trials_for =
        |mugs: &[&Mug], racks: &[&Rack], sentence_of: &Sentences<'_>, base: u64, obs: Observation| {
            let mut v = Vec::new();
            for (mi, m) in mugs.iter().enumerate() {
                for (ri, r) in racks.iter().enumerate() {
                    for (si, (text, hook)) in sentence_of(r, ri).into_iter().enumerate() {
                        for i in 0..o.trials {
                            v.push(Trial {
                                mug: m.meta.id.clone(),
                                rack: r.meta.id.clone(),
                                instruction: text.clone(),
                                hook,
                                seed: o.seed * 1_000_003
                                    + base
                                    + ((mi * 97 + ri) * 31 + si) as u64 * 1000
                                    + i as u64,
                                observation: obs,
                            });
                        }
                    }
                }
            }
            v
        };
    let arbitrary = |_: &Rack, _: usize| vec![(sentence("arbitrary"), None)];
    let each_hook = |r: &Rack, _: usize| {
        r.hooks
            .iter()
            .enumerate()
            .map(|(h, hk)| (sentence(&hk.label), Some(h)))
            .collect::<Vec<_>>()
    };

    if want("table1") {
        let regression = load(o.assets, &o.weights.join("regression"), gdc.clone())?;
        let mut rows = Vec::new();
        let mut js = Vec::new();
        for (name, p) in [
            ("LHGD (with language condition)", &lhgd),
            ("regression baseline (TAX-Pose-like)", &regression),
        ] {
            let mut cells = vec![name.to_string()];
            for (set, mugs) in [("seen", &seen), ("unseen", &unseen)] {
                let t = trials_for(mugs, &racks, &arbitrary, 1, Observation::TruePose);
                let r = summarise(
                    &format!("{name}, {set}"),
                    &run_trials(p, &demos, &t, o.k, &format!("table1 {set}")),
                );
                cells.push(format!(
                    "{} ({} nt, {} drop)",
                    pct(r.sr_total),
                    pct(r.sr_nt),
                    pct(r.drop)
                ));
                js.push(row_json(&r));
            }
            rows.push(cells);
        }
        rows.push(vec![
            "LHGD (without language condition)".into(),
            "not run: needs a model trained on the \"arbitrary\" sentence only (not shipped)".into(),
            "".into(),
        ]);
        report += "## Table I — multimodal (\"place the mug on the arbitrary rack\", success on either hook)\n\nCells: SR_total (SR_nt, drop test). Paper: TAX-Pose 0 / 0, LHGD without language 90.4 % / 86 %, LHGD with language 85.6 % / 84.8 % (seen / unseen).\n\n";
        report += &md_table(&["model", "seen mugs", "unseen mugs"], &rows);
        report += "\n";
        json_out.insert("table1".into(), Value::Array(js));
    }

    if want("table2") {
        let ds1 = load(o.assets, &o.weights.join("lhgd_ds1"), gdc.clone())?;
        let regression = load(o.assets, &o.weights.join("regression"), gdc.clone())?;
        let t = trials_for(&all, &racks, &each_hook, 2, Observation::TruePose);
        let mut rows = Vec::new();
        let mut js = Vec::new();
        let paper = [
            "29.2 % / 94.0 % / 23.36 / 0.0072",
            "33.6 % / 92.8 % / 22.12 / 0.0094",
            "TAX-Pose DS1: 2.8 % / – / 56.84 / 0.0093; DS2: 31.2 % / – / 16.94 / 0.0080",
        ];
        for ((name, p), pap) in [
            ("LHGD (Dataset 1)", &ds1),
            ("LHGD (Dataset 2)", &lhgd),
            ("regression (Dataset 2)", &regression),
        ]
        .into_iter()
        .zip(paper)
        {
            let r = summarise(name, &run_trials(p, &demos, &t, o.k, name));
            rows.push(vec![
                name.into(),
                pct(r.sr_nt),
                pct(r.sr_total),
                pct(r.drop),
                format!("{:.2}", r.eps_r),
                format!("{:.4}", r.eps_t),
                pap.to_string(),
            ]);
            js.push(row_json(&r));
        }
        report += "## Table II — single mode (the instruction names one hook; success only on it)\n\nThe paper reduces the rack to one hook; here the rack keeps both and the instruction selects one, which asks the same single-mode question of the model. Paper column: SR_nt / SR_total / ε_R / ε_t (TAX-Pose for the regression row, Dataset 1 / Dataset 2).\n\n";
        report += &md_table(
            &[
                "model",
                "SR_nt",
                "SR_total",
                "drop",
                "ε_R (°)",
                "ε_t (m)",
                "paper",
            ],
            &rows,
        );
        report += "\n";
        json_out.insert("table2".into(), Value::Array(js));
    }

    if want("table3") {
        let height = library.rack("rack_height")?;
        let mut rows = Vec::new();
        let mut js = Vec::new();
        let paper = ["99.2 % / 5.85 / 51.6 %", "97.6 % / 3.19 / 60.8 %"];
        for ((h, label), pap) in [(0usize, "higher"), (1, "lower")].into_iter().zip(paper) {
            let hook = height.hook_index(label).unwrap_or(h);
            let text = sentence(label);
            let t = trials_for(
                &all,
                &[height],
                &|_, _| vec![(text.clone(), Some(hook))],
                3,
                Observation::TruePose,
            );
            let r = summarise(&text, &run_trials(&lhgd, &demos, &t, o.k, label));
            rows.push(vec![
                text.clone(),
                pct(r.sr_total),
                format!("{:.2}", r.t_avg),
                pct(r.sr_nt),
                pct(r.right_hook),
                pct(r.drop),
                pap.into(),
            ]);
            js.push(row_json(&r));
        }
        let red = "place the mug on the red rack".to_string();
        let t = trials_for(
            &all,
            &[height],
            &|_, _| vec![(red.clone(), None)],
            4,
            Observation::TruePose,
        );
        let r = summarise(&red, &run_trials(&lhgd, &demos, &t, o.k, "red rack"));
        rows.push(vec![
            red.clone(),
            "rejected".into(),
            "/".into(),
            "/".into(),
            format!("rejected in {}", pct(r.rejected)),
            "/".into(),
            "0 % / / / 0 %".into(),
        ]);
        js.push(row_json(&r));
        report += "## Table III — language sensitivity (higher/lower rack)\n\nThe wrong instruction is refused with `UngroundedInstruction` (and the list of valid instructions) instead of producing a pose. Paper column: SR_total / T_avg / SR_nt.\n\n";
        report += &md_table(
            &[
                "instruction",
                "SR_total",
                "T_avg",
                "SR_nt",
                "right hook",
                "drop",
                "paper",
            ],
            &rows,
        );
        report += "\n";
        json_out.insert("table3".into(), Value::Array(js));
    }

    if want("fig9") {
        let t_cs = [1usize, 2, 3, 6, 10];
        let t = trials_for(&unseen, &racks, &each_hook, 5, Observation::TruePose);
        let mut js = Vec::new();
        let mut sr = Vec::new();
        let mut iters = Vec::new();
        let mut rows = Vec::new();
        for &t_c in &t_cs {
            let p = load(
                o.assets,
                &o.weights.join("lhgd"),
                GdcParams { t_c, ..gdc.clone() },
            )?;
            let r = summarise(
                &format!("t_c = {t_c}"),
                &run_trials(&p, &demos, &t, o.k, &format!("fig9 t_c={t_c}")),
            );
            sr.push((t_c as f64, r.sr_total * 100.0));
            iters.push((t_c as f64, r.t_avg));
            rows.push(vec![
                t_c.to_string(),
                pct(r.sr_total),
                format!("{:.2}", r.t_avg),
                pct(r.drop),
            ]);
            js.push(row_json(&r));
        }
        let path = o.out.join("fig9.png");
        let a = Chart {
            title: "Fig. 9a: success vs correction timestep (unseen mugs)".into(),
            x_label: "t_c".into(),
            y_label: "SR_total %".into(),
            log_y: false,
            series: vec![Series {
                name: "SR_total".into(),
                colour: [200, 60, 40],
                points: sr,
            }],
        }
        .render(640, 360);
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
        .render(640, 360);
        let mut img = image::RgbImage::new(1280, 360);
        image::imageops::replace(&mut img, &a, 0, 0);
        image::imageops::replace(&mut img, &b, 640, 0);
        std::fs::create_dir_all(o.out)?;
        img.save(&path)
            .with_context(|| format!("writing {}", path.display()))?;
        report += "## Fig. 9 — correction timestep t_c (unseen mugs, each hook named)\n\nThe paper finds t_c = 1 and 2 best, with fewer iterations at 1.\n\n";
        report += &md_table(&["t_c", "SR_total", "T_avg", "drop"], &rows);
        report += "\n![Fig. 9](fig9.png)\n\n";
        json_out.insert("fig9".into(), Value::Array(js));
    }

    if want("robustness") {
        let p8 = load(
            o.assets,
            &o.weights.join("lhgd"),
            GdcParams {
                proposals: 8,
                ..gdc.clone()
            },
        )?;
        let mut rows = Vec::new();
        let mut js = Vec::new();
        for (name, p, obs) in [
            (
                "true initial pose, P = 1 (the paper)",
                &lhgd,
                Observation::TruePose,
            ),
            ("true initial pose, P = 8 proposals", &p8, Observation::TruePose),
            ("pose perturbed ±5°, ±5 mm", &lhgd, Observation::Perturbed),
            (
                "pose withheld (estimated from the cloud)",
                &lhgd,
                Observation::Withheld,
            ),
            ("1 mm noise + half-view cloud", &lhgd, Observation::NoisyPartial),
        ] {
            let t = trials_for(&unseen, &racks, &each_hook, 6, obs);
            let r = summarise(name, &run_trials(p, &demos, &t, o.k, name));
            rows.push(vec![
                name.into(),
                pct(r.sr_nt),
                pct(r.sr_total),
                pct(r.drop),
                format!("{:.2}", r.t_avg),
                format!("{:.0}", r.ms),
            ]);
            js.push(row_json(&r));
        }
        report += "## Beyond the paper — GDC proposals and observation robustness (unseen mugs, each hook named)\n\n";
        report += &md_table(
            &["setting", "SR_nt", "SR_total", "drop", "T_avg", "ms per plan"],
            &rows,
        );
        report += "\n";
        json_out.insert("robustness".into(), Value::Array(js));
    }

    let secs = started.elapsed().as_secs_f64();
    report += &format!(
        "Run time: {secs:.0} s on {} threads.\n",
        rayon::current_num_threads()
    );
    json_out.insert("elapsed_s".into(), json!(secs));
    json_out.insert("trials_per_combination".into(), json!(o.trials));
    json_out.insert("k".into(), json!(o.k));
    std::fs::create_dir_all(o.out)?;
    let md_path: PathBuf = o.out.join("EVAL.md");
    std::fs::write(&md_path, &report).with_context(|| format!("writing {}", md_path.display()))?;
    std::fs::write(
        o.out.join("eval.json"),
        serde_json::to_string_pretty(&Value::Object(json_out))?,
    )?;
    Ok(format!(
        "{report}\nwrote {} and eval.json in {secs:.0} s\n",
        md_path.display()
    ))
}
