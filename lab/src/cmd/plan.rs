//! `lhgd plan`: one query from the command line — the ranked candidates as a
//! table, and the scene with them (best highlighted) as `plan.png` (and
//! `plan.obj` with `--obj`) in the `--out` folder.

use std::path::PathBuf;

use anyhow::{Context, Result};
use burn::prelude::Device;
use lhgd_engine::pipeline::{GoalQuery, Instruction, Pipeline, PipelineConfig};
use lhgd_engine::scene::mesh::TriMesh;
use lhgd_engine::scene::success::verdict;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::{ModelArgs, out_file};
use crate::dataset::samples::{CloudOptions, Placement, RandomScene};
use crate::render::{Camera, Drawable, RACK_GREY, render};
use crate::table;

/// The query's scene: the rack at a fixed spot, the mug held as in the demo
/// (one spot beside it, random orientation, seen whole).
pub const PLAN_PLACEMENT: Placement = Placement {
    rack_yaw: (0.0, 0.0),
    rack_x: (0.6, 0.6),
    rack_y: (0.0, 0.0),
    ..super::demo::DEMO_PLACEMENT
};

/// `lhgd plan` flags.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    pub model: ModelArgs,
    #[arg(long, default_value = "rack_height")]
    pub rack: String,
    #[arg(long, default_value = "mug_unseen_000")]
    pub mug: String,
    #[arg(long, default_value = "place the mug on the higher rack")]
    pub instruction: String,
    #[arg(long, default_value_t = 8)]
    pub k: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Withhold the mug's pose; the pipeline estimates it from the cloud.
    #[arg(long)]
    pub estimate_pose: bool,
    /// Collision checks on the completed cloud instead of the mug's mesh.
    #[arg(long)]
    pub unknown_mug: bool,
    /// Output folder; the picture is `plan.png` in it.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// Also write the rack and the ranked candidates as `plan.obj`.
    #[arg(long)]
    pub obj: bool,
}

pub fn run(o: &Args) -> Result<String> {
    let out_png = out_file(&o.out, "plan", "plan.png")?;
    let cfg = PipelineConfig::defaults(o.model.assets.clone(), o.model.weights()?.to_path_buf());
    let p = Pipeline::load(cfg, &Device::flex()).context("loading the pipeline")?;
    let mug = p.assets.mug(&o.mug)?;
    let rack = p.assets.rack(&o.rack)?;
    let mut rng = ChaCha8Rng::seed_from_u64(o.seed);
    let RandomScene {
        rack_pose,
        mug_pose,
        cloud,
    } = RandomScene::draw(mug, &PLAN_PLACEMENT, &CloudOptions::default(), &mut rng);
    let q = GoalQuery {
        rack: o.rack.clone(),
        rack_pose,
        mug_pose: (!o.estimate_pose).then_some(mug_pose),
        known_mug: (!o.unknown_mug).then(|| o.mug.to_string()),
        instruction: Instruction::Text(o.instruction.clone()),
        cloud,
        k: o.k,
        seed: o.seed,
        skip_gdc: false,
        deadline: None,
    };
    let a = p
        .plan(&[q])
        .remove(0)
        .map_err(|e| anyhow::anyhow!("{e} (status {:?})", e.status()))?;
    let mut rows = vec![
        [
            "rank",
            "hook",
            "overlap",
            "iterations",
            "C_GDC",
            "goal x y z (m)",
            "success",
        ]
        .map(String::from)
        .to_vec(),
    ];
    let mut meshes: Vec<(TriMesh, [u8; 3])> = vec![(rack.mesh.transformed(&rack_pose), RACK_GREY)];
    for (i, c) in a.candidates.iter().enumerate() {
        let v = verdict(mug, &c.goal, rack, &rack_pose);
        let t = c.goal.translation;
        rows.push(vec![
            (i + 1).to_string(),
            rack.hooks[c.hook].label.clone(),
            if c.overlap { "yes" } else { "no" }.into(),
            c.iterations.to_string(),
            format!("{:.2e}", c.c_gdc),
            format!("{:.3} {:.3} {:.3}", t.x, t.y, t.z),
            if v.success { "yes" } else { "no" }.into(),
        ]);
        let colour = if i == 0 { [214, 60, 50] } else { [150, 180, 210] };
        meshes.push((mug.mesh.transformed(&c.goal), colour));
    }
    // Draw the best last so it stays visible.
    meshes[1..].reverse();
    let items: Vec<Drawable<'_>> = meshes
        .iter()
        .map(|(m, c)| Drawable { mesh: m, colour: *c })
        .collect();
    render(&items, &Camera::default(), 800, 800)
        .save(&out_png)
        .with_context(|| format!("writing {}", out_png.display()))?;
    let mut wrote = out_png.display().to_string();
    if o.obj {
        let mut all = TriMesh::default();
        for (m, _) in &meshes {
            all.append(m);
        }
        let obj = out_png.with_extension("obj");
        std::fs::write(&obj, all.to_obj("lhgd plan: rack and ranked candidates"))
            .with_context(|| format!("writing {}", obj.display()))?;
        wrote = format!("{wrote} and {}", obj.display());
    }
    let t = a.timings;
    Ok(format!(
        "{}\n{} candidates; timings: validate {} µs, encode {} µs, diffusion {} µs, GDC {} µs, total {} µs\nwrote {}\n",
        table::format(&rows),
        a.candidates.len(),
        t.validate_us,
        t.encode_us,
        t.diffusion_us,
        t.gdc_us,
        t.total_us,
        wrote
    ))
}
