//! `lhgd show-scene`: every rack with a mug hung on each hook, as a PNG (and
//! optionally an OBJ), plus a table of the success test on those placements.

use std::path::Path;

use anyhow::{Context, Result, bail};
use lhgd_engine::geometry::{Pose, Real};
use lhgd_engine::scene::mesh::TriMesh;
use lhgd_engine::scene::success::verdict;
use lhgd_engine::scene::{AssetLibrary, HangSide, hang_pose};

use crate::render::{Camera, Drawable, PALETTE, RACK_GREY, render, tile};
use crate::table;

/// Where along the rod the hand-built placements thread the handle.
const HANG_AT: Real = 0.6;

pub struct Options<'a> {
    pub assets: &'a Path,
    pub out_png: &'a Path,
    pub out_obj: Option<&'a Path>,
    /// Only this rack (default: all).
    pub rack: Option<&'a str>,
    pub panel_px: u32,
}

/// Render the scene(s); returns the success table.
pub fn run(opts: &Options<'_>) -> Result<String> {
    let lib = AssetLibrary::load(opts.assets).context("loading assets")?;
    let racks: Vec<_> = match opts.rack {
        Some(id) => vec![lib.rack(id)?],
        None => lib.racks.iter().collect(),
    };
    if lib.mugs.is_empty() {
        bail!("{}: the asset folder holds no mugs", opts.assets.display());
    }
    let mut rows = vec![
        [
            "rack",
            "hook",
            "mug",
            "side",
            "threaded",
            "penetration mm",
            "success",
        ]
        .map(String::from)
        .to_vec(),
    ];
    let mut panels = Vec::new();
    let mut scene_obj = TriMesh::default();
    for (ri, rack) in racks.iter().enumerate() {
        // Lay racks out side by side in the OBJ export.
        let offset = Pose::translation(0.45 * ri as Real, 0.0, 0.0);
        let mut meshes: Vec<(TriMesh, [u8; 3])> = vec![(rack.mesh.clone(), RACK_GREY)];
        for hook in 0..rack.hooks.len() {
            let mi = (ri * rack.hooks.len() + hook) % lib.mugs.len();
            let mug = &lib.mugs[mi];
            let side = if hook % 2 == 0 {
                HangSide::Left
            } else {
                HangSide::Right
            };
            let Some(pose) = hang_pose(mug, rack, hook, side, HANG_AT) else {
                continue;
            };
            let v = verdict(mug, &pose, rack, &Pose::IDENTITY);
            rows.push(vec![
                rack.meta.id.clone(),
                rack.hooks[hook].label.clone(),
                mug.meta.id.clone(),
                format!("{side:?}").to_lowercase(),
                v.hook.map_or("no".into(), |h| rack.hooks[h].label.clone()),
                format!("{:.2}", v.penetration * 1e3),
                if v.success { "yes" } else { "NO" }.into(),
            ]);
            meshes.push((mug.mesh.transformed(&pose), PALETTE[mi % PALETTE.len()]));
        }
        let items: Vec<Drawable<'_>> = meshes
            .iter()
            .map(|(m, c)| Drawable { mesh: m, colour: *c })
            .collect();
        panels.push(render(&items, &Camera::default(), opts.panel_px, opts.panel_px));
        for (m, _) in &meshes {
            scene_obj.append(&m.transformed(&offset));
        }
    }
    let cols = panels.len().min(3);
    let img = tile(&panels, cols);
    if let Some(dir) = opts.out_png.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    img.save(opts.out_png)
        .with_context(|| format!("writing {}", opts.out_png.display()))?;
    if let Some(obj) = opts.out_obj {
        std::fs::write(obj, scene_obj.to_obj("lhgd show-scene: racks with hung mugs"))
            .with_context(|| format!("writing {}", obj.display()))?;
    }
    Ok(table::format(&rows))
}

/// Options of `lhgd show-demos`.
pub struct DemoView<'a> {
    pub assets: &'a Path,
    pub dataset: &'a Path,
    pub rack: &'a str,
    /// Hook label; all hooks of the rack when `None`.
    pub hook: Option<&'a str>,
    pub out_png: &'a Path,
    pub panel_px: u32,
    /// At most this many demos drawn per panel.
    pub max_demos: usize,
}

/// Render the demonstrations of one rack (one panel per hook, every mug at
/// its physics rest pose), so a person can see that the mugs hang.
pub fn run_demos(v: &DemoView<'_>) -> Result<String> {
    let lib = AssetLibrary::load(v.assets).context("loading assets")?;
    let data = crate::dataset::file::Dataset::read(v.dataset)?;
    let rack = lib.rack(v.rack)?;
    let hooks: Vec<usize> = match v.hook {
        Some(label) => vec![rack.hook_index(label).with_context(|| {
            format!(
                "rack `{}` has no hook `{label}`; its hooks: {}",
                rack.meta.id,
                rack.hooks
                    .iter()
                    .map(|h| h.label.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        })?],
        None => (0..rack.hooks.len()).collect(),
    };
    let mut panels = Vec::new();
    let mut lines = String::new();
    for hook in hooks {
        let demos: Vec<_> = data
            .demos
            .iter()
            .filter(|d| d.rack == rack.meta.id && d.hook == hook)
            .collect();
        let mut meshes: Vec<(TriMesh, [u8; 3])> = vec![(rack.mesh.clone(), RACK_GREY)];
        for (i, d) in demos.iter().take(v.max_demos).enumerate() {
            let mug = lib.mug(&d.mug)?;
            let p = lhgd_engine::geometry::pose_from_array(d.goal)?;
            meshes.push((mug.mesh.transformed(&p), PALETTE[i % PALETTE.len()]));
        }
        lines.push_str(&format!(
            "{}/{}: {} demos ({} drawn)\n",
            rack.meta.id,
            rack.hooks[hook].label,
            demos.len(),
            demos.len().min(v.max_demos)
        ));
        let items: Vec<Drawable<'_>> = meshes
            .iter()
            .map(|(m, c)| Drawable { mesh: m, colour: *c })
            .collect();
        panels.push(render(&items, &Camera::default(), v.panel_px, v.panel_px));
    }
    let img = tile(&panels, panels.len().min(3));
    img.save(v.out_png)
        .with_context(|| format!("writing {}", v.out_png.display()))?;
    Ok(format!("{lines}wrote {}\n", v.out_png.display()))
}
