//! `lhgd rack import`: a user's own rack mesh and the JSON naming its hooks
//! made into a rack asset a rack-general model serves without retraining
//! ([`lhgd_engine::scene::rack_import`] does the geometry); `lhgd rack
//! example`: a rack mesh and hooks file written as a user's modeller would
//! (millimetres, y up), to try the import on.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use lhgd_engine::geometry::Real;
use lhgd_engine::language::RackFacts;
use lhgd_engine::scene::Rack;
use lhgd_engine::scene::import::Units;
use lhgd_engine::scene::library::{Index, RackEntry};
use lhgd_engine::scene::rack::{HookParams, Mount, RackParams, Section};
use lhgd_engine::scene::rack_family::RackSplit;
use lhgd_engine::scene::rack_import::{RackUp, as_modeller_file, import_rack, read_spec};

use super::mug::UnitsArg;
use crate::table;

/// `lhgd rack` subcommands.
#[derive(clap::Subcommand, Debug)]
pub enum Command {
    /// Import a rack mesh (OBJ or STL) with a JSON listing its hooks'
    /// centrelines: units, up axis, watertightness and hooks checked, rack
    /// frame, collision parts; registered in the assets folder's index.json.
    Import(ImportArgs),
    /// Write an example rack (a wall board with three pegs) as a user's
    /// modeller would: `my_rack.obj` in millimetres with y up, and
    /// `my_rack.hooks.json`.
    Example(ExampleArgs),
}

/// `lhgd rack` flags.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum RackUpArg {
    Y,
    Z,
}

/// `lhgd rack import` flags.
#[derive(clap::Args, Debug)]
pub struct ImportArgs {
    /// The mesh: `.obj` or `.stl`.
    pub path: PathBuf,
    /// The hooks file: `{"hooks": [{"centreline": [[x, y, z], …], "section":
    /// {"kind": "round", "radius": r}, "names": ["blue"]}], "front": [x, y, z]}`,
    /// in the mesh file's units and axes (default: `<mesh>.hooks.json`).
    #[arg(long)]
    pub hooks: Option<PathBuf>,
    #[arg(long, default_value = "assets")]
    pub assets: PathBuf,
    /// Folder the rack's `<id>.obj` and `<id>.json` go to (default:
    /// `<assets>/racks`, registered in index.json). Elsewhere, name the JSON
    /// by path in the daemon's `racks`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The rack's id (default: the file's name); letters, digits, `_` and `-`.
    #[arg(long)]
    pub id: Option<String>,
    #[arg(long, value_enum, default_value = "auto")]
    pub units: UnitsArg,
    /// Which file axis points up.
    #[arg(long, value_enum, default_value = "z")]
    pub up: RackUpArg,
    /// Replace a user rack of the same id.
    #[arg(long)]
    pub force: bool,
}

/// `lhgd rack example` flags.
#[derive(clap::Args, Debug)]
pub struct ExampleArgs {
    #[arg(long, default_value = ".")]
    pub out: PathBuf,
}

pub fn run(a: &Args) -> Result<String> {
    match &a.command {
        Command::Import(i) => import(i),
        Command::Example(e) => example(e),
    }
}

fn import(a: &ImportArgs) -> Result<String> {
    let id = super::import_id(a.id.as_deref(), &a.path, "user_rack")?;
    let hooks_path = a
        .hooks
        .clone()
        .unwrap_or_else(|| a.path.with_extension("hooks.json"));
    let out = a.out.clone().unwrap_or_else(|| a.assets.join("racks"));
    let register = out == a.assets.join("racks");
    let index_path = a.assets.join("index.json");
    let mut index: Option<Index> = None;
    if register {
        let text = std::fs::read_to_string(&index_path).with_context(|| {
            format!(
                "reading {} (point --assets at a folder made by `lhgd assets`, or give --out to write the rack elsewhere)",
                index_path.display()
            )
        })?;
        let ix: Index =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", index_path.display()))?;
        if ix.racks.contains(&id) {
            bail!("--id {id}: one of the paper's racks has that id; choose another");
        }
        if let Some(e) = ix.family_racks.iter().find(|e| e.id == id) {
            if e.split != RackSplit::User {
                bail!(
                    "--id {id}: a rack of the family ({}) has that id; choose another",
                    e.split.name()
                );
            }
            if !a.force {
                bail!("--id {id}: a user rack of that id is registered already; give --force to replace it");
            }
        }
        index = Some(ix);
    }
    let spec = read_spec(&hooks_path)?;
    let units = match a.units {
        UnitsArg::Auto => Units::Auto,
        UnitsArg::M => Units::Metres,
        UnitsArg::Cm => Units::Centimetres,
        UnitsArg::Mm => Units::Millimetres,
    };
    let up = match a.up {
        RackUpArg::Y => RackUp::Y,
        RackUpArg::Z => RackUp::Z,
    };
    // VHACD can panic inside parry; the import catches it and answers an error.
    let imported =
        super::without_panic_messages(|| import_rack(&a.path, &spec, &hooks_path, &id, units, up))?;
    let files = imported
        .rack
        .write(&out)
        .with_context(|| format!("writing the rack to {}", out.display()))?;
    if let Some(mut ix) = index {
        ix.family_racks.retain(|e| e.id != id);
        ix.family_racks.push(RackEntry {
            id: id.clone(),
            split: RackSplit::User,
        });
        let mut text = serde_json::to_string_pretty(&ix)?;
        text.push('\n');
        std::fs::write(&index_path, text).with_context(|| format!("writing {}", index_path.display()))?;
    }
    let json = files
        .iter()
        .find(|f| f.extension().is_some_and(|e| e == "json"))
        .cloned()
        .unwrap_or_default();
    Ok(format!(
        "{}\n{}\n{}\nwrote {}{}\nserve it: add \"{}\" to `racks` in the daemon's config (with weights = a rack-general model, e.g. assets/weights/lhgd_racks)\n",
        imported
            .report
            .iter()
            .map(|l| format!("- {l}"))
            .collect::<Vec<_>>()
            .join("\n"),
        hook_table(&imported.rack),
        instructions(&imported.rack),
        files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        if register {
            format!(" and registered `{id}` in {}", index_path.display())
        } else {
            String::new()
        },
        json.display()
    ))
}

/// One row per hook: what grounding sees of it.
fn hook_table(rack: &Rack) -> String {
    let facts = RackFacts::of(rack);
    let mut rows = vec![
        [
            "hook",
            "names",
            "height mm",
            "length mm",
            "tilt°",
            "turn°",
            "section",
            "left→right mm",
        ]
        .map(String::from)
        .to_vec(),
    ];
    for (h, f) in rack.hooks.iter().zip(&facts.hooks) {
        rows.push(vec![
            h.label.clone(),
            f.names.join(" "),
            format!("{:.0}", f.height * 1e3),
            format!("{:.0}", f.length * 1e3),
            format!("{:.0}", f.tilt_deg),
            format!("{:.0}", f.turn_deg),
            h.section.to_string(),
            format!("{:.0}", f.lateral * 1e3),
        ]);
    }
    table::format(&rows)
}

/// The instructions valid on the rack, each with the hook it picks.
fn instructions(rack: &Rack) -> String {
    let facts = RackFacts::of(rack);
    let lines: Vec<String> = facts
        .valid()
        .iter()
        .map(|s| match lhgd_engine::language::ground(s, &facts) {
            Ok(g) => format!(
                "  \"{s}\" → {}",
                g.hook.map_or("any hook".into(), |h| rack.hooks[h].label.clone())
            ),
            Err(e) => format!("  \"{s}\" → {e}"),
        })
        .collect();
    format!("instructions this rack understands:\n{}", lines.join("\n"))
}

/// The example rack: a wall board with three pegs side by side — a short
/// low one, a long one, a tilted one with a J tip.
pub fn example_params() -> RackParams {
    let peg = |height: Real, length: Real, tilt_deg: Real, tip_deg: Real, lateral: Real| HookParams {
        label: String::new(),
        height,
        azimuth_deg: 0.0,
        tilt_deg,
        bend_deg: 0.0,
        length,
        section: Section::Round { radius: 0.006 },
        tip_deg,
        lateral,
    };
    RackParams {
        id: "my_rack".into(),
        base_half: [0.0, 0.26, 0.0],
        post_radius: 0.01,
        post_height: 0.36,
        hooks: vec![
            peg(0.20, 0.10, 0.0, 0.0, -0.16),
            peg(0.26, 0.17, 0.0, 0.0, 0.0),
            peg(0.22, 0.13, 20.0, 60.0, 0.16),
        ],
        mount: Mount::Wall,
    }
}

fn example(e: &ExampleArgs) -> Result<String> {
    let rack = Rack::generate(&example_params())?;
    std::fs::create_dir_all(&e.out).with_context(|| format!("creating {}", e.out.display()))?;
    // As a y-up modeller in millimetres stores it; the owner names two pegs and
    // says where the board's front is (where its pegs point: +x in the file too).
    let (mesh, mut spec) = as_modeller_file(&rack);
    for (h, name) in [(0, "small"), (2, "blue")] {
        spec.hooks[h].names = vec![name.to_string()];
    }
    spec.front = Some([1.0, 0.0, 0.0]);
    let obj = e.out.join("my_rack.obj");
    std::fs::write(&obj, mesh.to_obj("an example rack, millimetres, y up"))
        .with_context(|| format!("writing {}", obj.display()))?;
    let hooks = e.out.join("my_rack.hooks.json");
    std::fs::write(&hooks, serde_json::to_string_pretty(&spec)? + "\n")
        .with_context(|| format!("writing {}", hooks.display()))?;
    Ok(format!(
        "wrote {} and {}\nimport it: lhgd rack import {} --up y\n",
        obj.display(),
        hooks.display(),
        obj.display()
    ))
}
