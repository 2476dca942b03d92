//! `lhgd show-scene`: every rack with a mug hung on each hook, as a PNG (and
//! optionally an OBJ), plus a table of the success test on those placements;
//! `lhgd show-demos`: the physics demonstrations of one rack.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use lhgd_engine::geometry::{Pose, Real};
use lhgd_engine::scene::mesh::TriMesh;
use lhgd_engine::scene::rack_family::RackSplit;
use lhgd_engine::scene::success::verdict;
use lhgd_engine::scene::{AssetLibrary, HangSide, Rack, hang_pose};

use super::{dataset_file, out_file};
use crate::render::{Camera, Drawable, PALETTE, RACK_GREY, render, tile};
use crate::table;

/// Where along the rod the hand-built placements thread the handle.
const HANG_AT: Real = 0.6;

/// `lhgd show-scene` flags.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[arg(long, default_value = "assets")]
    pub assets: PathBuf,
    /// Output folder; the picture is `scene.png` in it.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    /// Also write the scene as `scene.obj` in the output folder.
    #[arg(long, num_args = 0..=1, value_name = "OLD_PATH")]
    pub obj: Option<Option<PathBuf>>,
    /// Only these racks (ids of the paper's racks or of the rack family; repeatable).
    #[arg(long)]
    pub rack: Vec<String>,
    /// The rack family's racks of this split instead of the paper's
    /// (`train`, `unseen`, `out-of-family`), at most `--limit` of them.
    #[arg(long, value_enum, conflicts_with = "rack")]
    pub family: Option<FamilySplit>,
    #[arg(long, default_value_t = 12)]
    pub limit: usize,
    /// Panel size in pixels.
    #[arg(long, default_value_t = 480)]
    pub panel_px: u32,
}

/// A split of the rack family, as a flag value.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum FamilySplit {
    Train,
    Unseen,
    OutOfFamily,
}

impl From<FamilySplit> for RackSplit {
    fn from(s: FamilySplit) -> RackSplit {
        match s {
            FamilySplit::Train => RackSplit::Train,
            FamilySplit::Unseen => RackSplit::Unseen,
            FamilySplit::OutOfFamily => RackSplit::OutOfFamily,
        }
    }
}

/// Render the scene(s); returns the success table and what was written.
pub fn run(opts: &Args) -> Result<String> {
    if let Some(Some(path)) = &opts.obj {
        bail!(
            "`--obj {}`: --obj is a flag now; it writes scene.obj beside scene.png in the --out folder",
            path.display()
        );
    }
    let out_png = out_file(&opts.out, "show-scene", "scene.png")?;
    let lib = AssetLibrary::load(&opts.assets).context("loading assets")?;
    let racks: Vec<Rack> = match (&opts.family, opts.rack.as_slice()) {
        (Some(split), _) => {
            let mut r = lib.load_family(&[(*split).into()])?;
            if r.is_empty() {
                bail!(
                    "{}: no family racks of that split; make them with `lhgd assets`",
                    opts.assets.display()
                );
            }
            r.truncate(opts.limit);
            r
        }
        (None, []) => lib.racks.clone(),
        (None, ids) => ids
            .iter()
            .map(|id| match lib.rack(id) {
                Ok(r) => Ok(r.clone()),
                Err(_) => lib.load_family_rack(id),
            })
            .collect::<Result<_, _>>()?,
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
    img.save(&out_png)
        .with_context(|| format!("writing {}", out_png.display()))?;
    let mut wrote = out_png.display().to_string();
    if opts.obj.is_some() {
        let obj = out_png.with_extension("obj");
        std::fs::write(&obj, scene_obj.to_obj("lhgd show-scene: racks with hung mugs"))
            .with_context(|| format!("writing {}", obj.display()))?;
        wrote = format!("{wrote} and {}", obj.display());
    }
    Ok(format!("{}wrote {wrote}\n", table::format(&rows)))
}

/// `lhgd show-demos` flags.
#[derive(clap::Args, Debug)]
pub struct DemoView {
    #[arg(long, default_value = "assets")]
    pub assets: PathBuf,
    /// The dataset: the folder `lhgd dataset --out` wrote, or its file.
    #[arg(long, default_value = "data/ds2")]
    pub dataset: PathBuf,
    #[arg(long, default_value = "rack_height")]
    pub rack: String,
    /// Only this hook label (default: every hook of the rack).
    #[arg(long)]
    pub hook: Option<String>,
    /// Output folder; the picture is `demos.png` in it.
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
    #[arg(long, default_value_t = 480)]
    pub panel_px: u32,
    /// At most this many demos drawn per panel.
    #[arg(long, default_value_t = 12)]
    pub max_demos: usize,
}

/// Render the demonstrations of one rack (one panel per hook, every mug at
/// its physics rest pose), so a person can see that the mugs hang.
pub fn run_demos(v: &DemoView) -> Result<String> {
    let out_png = out_file(&v.out, "show-demos", "demos.png")?;
    let lib = AssetLibrary::load(&v.assets).context("loading assets")?;
    let data = crate::dataset::file::Dataset::read(&dataset_file(&v.dataset))?;
    let rack = lib.rack(&v.rack)?;
    let hooks: Vec<usize> = match v.hook.as_deref() {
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
    img.save(&out_png)
        .with_context(|| format!("writing {}", out_png.display()))?;
    Ok(format!("{lines}wrote {}\n", out_png.display()))
}
