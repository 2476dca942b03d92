//! `lhgd plan`: one query from the command line — the ranked candidates as a
//! table, and the scene with them (best highlighted) as PNG or OBJ.

use std::path::Path;

use anyhow::{Context, Result};
use burn::prelude::Device;
use lhgd_engine::geometry::{Vec3, pose, random_rotation};
use lhgd_engine::pipeline::{GoalQuery, Instruction, Pipeline, PipelineConfig};
use lhgd_engine::scene::mesh::TriMesh;
use lhgd_engine::scene::success::verdict;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::render::{Camera, Drawable, RACK_GREY, render};
use crate::table;

pub struct Options<'a> {
    pub assets: &'a Path,
    pub weights: &'a Path,
    pub rack: &'a str,
    pub mug: &'a str,
    pub instruction: &'a str,
    pub k: usize,
    pub seed: u64,
    /// Withhold the mug's pose: the pipeline estimates it from the cloud.
    pub estimate_pose: bool,
    /// GDC on the completed cloud instead of the mug's mesh.
    pub unknown_mug: bool,
    pub out: &'a Path,
}

pub fn run(o: &Options<'_>) -> Result<String> {
    let cfg = PipelineConfig::defaults(o.assets.to_path_buf(), o.weights.to_path_buf());
    let p = Pipeline::load(cfg, &Device::flex()).context("loading the pipeline")?;
    let mug = p.assets.mug(o.mug)?;
    let rack = p.assets.rack(o.rack)?;
    let mut rng = ChaCha8Rng::seed_from_u64(o.seed);
    let rack_pose = pose(lhgd_engine::geometry::Rot::IDENTITY, Vec3::new(0.6, 0.0, 0.0));
    let mug_pose = pose(random_rotation(&mut rng), Vec3::new(0.3, -0.3, 0.2));
    let cloud: Vec<Vec3> = mug
        .sample_cloud(1024, &mut rng)
        .into_iter()
        .map(|q| mug_pose.transform_point(q))
        .collect();
    let q = GoalQuery {
        rack: o.rack.into(),
        rack_pose,
        mug_pose: (!o.estimate_pose).then_some(mug_pose),
        known_mug: (!o.unknown_mug).then(|| o.mug.to_string()),
        instruction: Instruction::Text(o.instruction.into()),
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
    match o.out.extension().and_then(|e| e.to_str()) {
        Some("obj") => {
            let mut all = TriMesh::default();
            for (m, _) in &meshes {
                all.append(m);
            }
            std::fs::write(o.out, all.to_obj("lhgd plan: rack and ranked candidates"))
                .with_context(|| format!("writing {}", o.out.display()))?;
        }
        _ => {
            let items: Vec<Drawable<'_>> = meshes
                .iter()
                .map(|(m, c)| Drawable { mesh: m, colour: *c })
                .collect();
            render(&items, &Camera::default(), 800, 800)
                .save(o.out)
                .with_context(|| format!("writing {}", o.out.display()))?;
        }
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
        o.out.display()
    ))
}
