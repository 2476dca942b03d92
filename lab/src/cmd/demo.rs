//! `lhgd demo`: the whole system in one command. Loads the pipeline (assets,
//! shipped weights, IGSO(3) tables, GDC models), asks for K goal poses for every
//! instruction of every rack — plus the paper's wrong "red rack" — for one mug
//! at a random pose in front of a randomly placed rack, checks each answer with
//! the success test and the physics drop test, and renders the best candidates.

use std::path::PathBuf;

use anyhow::{Context, Result};
use burn::prelude::Device;
use lhgd_engine::language::sentence;
use lhgd_engine::pipeline::{GoalQuery, Instruction, Pipeline, PipelineConfig};
use lhgd_engine::scene::mesh::TriMesh;
use lhgd_engine::scene::success::verdict;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{ModelArgs, out_file};
use crate::dataset::samples::{CloudOptions, Placement, RandomScene};
use crate::physics::drop_test;
use crate::render::{Camera, Drawable, PALETTE, RACK_GREY, render, tile};
use crate::table;

/// The demo's scene: the rack anywhere on the table, the mug held at one spot
/// beside it in a random orientation, seen whole (a fused scan: `CloudOptions::default`).
pub const DEMO_PLACEMENT: Placement = Placement {
    rack_yaw: (-3.1, 3.1),
    rack_x: (0.4, 0.8),
    rack_y: (-0.3, 0.3),
    mug_x: (0.3, 0.3),
    mug_y: (-0.3, -0.3),
    mug_z: (0.2, 0.2),
};

/// `lhgd demo` flags.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub model: ModelArgs,
    #[arg(long, default_value = "mug_unseen_000")]
    pub mug: String,
    #[arg(long, default_value_t = 32)]
    pub k: usize,
    /// Reverse-diffusion steps (default: as trained).
    #[arg(long)]
    pub steps: Option<usize>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder; the picture is `demo.png` in it.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// Treat the mug as unknown: collision checks on its completed cloud
    /// (body of revolution + mirrored handle) instead of its mesh.
    #[arg(long)]
    pub unknown_mug: bool,
}

pub fn run(o: &Args) -> Result<String> {
    let out_png = out_file(&o.out, "demo", "demo.png")?;
    let cfg = PipelineConfig {
        steps: o.steps,
        ..PipelineConfig::defaults(o.model.assets.clone(), o.model.weights()?.to_path_buf())
    };
    let t = std::time::Instant::now();
    let p = Pipeline::load(cfg, &Device::flex()).context("loading the pipeline")?;
    let load_ms = t.elapsed().as_secs_f64() * 1e3;
    let mug = p.assets.mug(&o.mug)?;
    let mut rng = ChaCha8Rng::seed_from_u64(o.seed);
    let mut rows = vec![
        [
            "instruction",
            "answer",
            "top-1 hook",
            "top-1 success",
            "top-1 drop test",
            "threaded (raw)",
            "free",
            "ms",
        ]
        .map(String::from)
        .to_vec(),
    ];
    let mut panels = Vec::new();
    let mut ok_top1 = 0;
    let mut asked = 0;
    for rack in &p.assets.racks {
        let RandomScene {
            rack_pose,
            mug_pose,
            cloud,
        } = RandomScene::draw(mug, &DEMO_PLACEMENT, &CloudOptions::default(), &mut rng);
        let mut instructions: Vec<String> = rack.hooks.iter().map(|h| sentence(&h.label)).collect();
        instructions.push(sentence("arbitrary"));
        if rack.meta.id == "rack_height" {
            instructions.push("place the mug on the red rack".into());
        }
        let mut meshes: Vec<(TriMesh, [u8; 3])> = vec![(rack.mesh.transformed(&rack_pose), RACK_GREY)];
        for (qi, text) in instructions.iter().enumerate() {
            let q = GoalQuery {
                rack: rack.meta.id.clone(),
                rack_pose,
                mug_pose: Some(mug_pose),
                known_mug: (!o.unknown_mug).then(|| o.mug.to_string()),
                instruction: Instruction::Text(text.clone()),
                cloud: cloud.clone(),
                k: o.k,
                seed: o.seed * 1000 + qi as u64,
                skip_gdc: false,
                deadline: None,
            };
            let raw = p
                .plan(&[GoalQuery {
                    skip_gdc: true,
                    ..q.clone()
                }])
                .remove(0);
            match p.plan(&[q]).remove(0) {
                Err(e) => rows.push(vec![
                    text.clone(),
                    format!("rejected ({:?})", e.status()),
                    "-".into(),
                    "-".into(),
                    "-".into(),
                    "-".into(),
                    "-".into(),
                    "-".into(),
                ]),
                Ok(a) => {
                    asked += 1;
                    let best = a.candidates[0];
                    let v = verdict(mug, &best.goal, rack, &rack_pose);
                    let drop = drop_test(mug, &best.goal, rack, &rack_pose);
                    let named = a.hook.as_ref().and_then(|h| rack.hook_index(h));
                    let right = named.is_none_or(|h| v.hook == Some(h));
                    if v.success && right {
                        ok_top1 += 1;
                    }
                    let threaded = raw
                        .as_ref()
                        .map(|r| {
                            r.candidates
                                .iter()
                                .filter(|c| {
                                    let vv = verdict(mug, &c.goal, rack, &rack_pose);
                                    vv.hook.is_some() && named.is_none_or(|h| vv.hook == Some(h))
                                })
                                .count()
                        })
                        .unwrap_or(0);
                    rows.push(vec![
                        text.clone(),
                        format!("{} candidates", a.candidates.len()),
                        rack.hooks[best.hook].label.clone(),
                        if v.success && right { "yes" } else { "no" }.into(),
                        if drop.hangs { "hangs" } else { "falls" }.into(),
                        format!("{threaded}/{}", o.k),
                        format!("{}/{}", a.candidates.iter().filter(|c| !c.overlap).count(), o.k),
                        format!("{:.1}", a.timings.total_us as f64 / 1e3),
                    ]);
                    if qi < rack.hooks.len() {
                        meshes.push((mug.mesh.transformed(&best.goal), PALETTE[qi % PALETTE.len()]));
                    }
                }
            }
        }
        let items: Vec<Drawable<'_>> = meshes
            .iter()
            .map(|(m, c)| Drawable { mesh: m, colour: *c })
            .collect();
        panels.push(render(&items, &Camera::default(), 420, 420));
    }
    tile(&panels, 3)
        .save(&out_png)
        .with_context(|| format!("writing {}", out_png.display()))?;
    Ok(format!(
        "pipeline loaded in {load_ms:.0} ms; mug {} ({}), K = {}\n{}\ntop-1 success on the named hook: {ok_top1}/{asked}\nwrote {} (top-1 goal of each hook instruction)\n",
        o.mug,
        if o.unknown_mug {
            "treated as unknown: GDC on its completed cloud"
        } else {
            "known: GDC on its mesh"
        },
        o.k,
        table::format(&rows),
        out_png.display()
    ))
}
