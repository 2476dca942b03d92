//! `lhgd mug import`: a user's own mug mesh (OBJ or STL, as scanned, downloaded
//! or exported) made into a mug asset the daemon and `lhgd plan` serve as a
//! known mug ([`lhgd_engine::scene::import`] does the geometry).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use lhgd_engine::scene::asset::ASSET_FORMAT;
use lhgd_engine::scene::import::{ImportOptions, Units, UpAxis, import_mug};
use lhgd_engine::scene::library::{Index, IndexEntry};
use lhgd_engine::scene::mug::MugSplit;

/// `lhgd mug` subcommands.
#[derive(clap::Subcommand, Debug)]
pub enum Command {
    /// Import a mug mesh (OBJ or STL): units and up axis detected or given,
    /// canonical mug frame, handle loop and opening found, collision parts,
    /// mass; registered in the assets folder's index.json.
    Import(ImportArgs),
}

/// `lhgd mug` flags.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum UnitsArg {
    Auto,
    M,
    Cm,
    Mm,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum UpArg {
    Auto,
    Y,
    Z,
}

/// `lhgd mug import` flags.
#[derive(clap::Args, Debug)]
pub struct ImportArgs {
    /// The mesh: `.obj` or `.stl`.
    pub path: PathBuf,
    /// Asset folder whose `index.json` registers the mug (so `--mug ID` and the
    /// daemon's `known_mugs = ["ID"]` or `["*"]` find it).
    #[arg(long, default_value = "assets")]
    pub assets: PathBuf,
    /// Folder the mug's `<id>.obj` and `<id>.json` go to (default:
    /// `<assets>/mugs`). Elsewhere, the mug is not registered: name its JSON by
    /// path in the daemon's `known_mugs`.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The mug's id (default: the file's name); letters, digits, `_` and `-`.
    #[arg(long)]
    pub id: Option<String>,
    #[arg(long, value_enum, default_value = "auto")]
    pub units: UnitsArg,
    /// Which file axis points from the mug's bottom to its rim.
    #[arg(long, value_enum, default_value = "auto")]
    pub up: UpArg,
    /// Mass in kg (default: from the enclosed volume, as stoneware).
    #[arg(long)]
    pub mass: Option<f32>,
    /// Replace a mug of the same id.
    #[arg(long)]
    pub force: bool,
}

pub fn run(a: &Args) -> Result<String> {
    match &a.command {
        Command::Import(i) => import(i),
    }
}

fn import(a: &ImportArgs) -> Result<String> {
    let id = super::import_id(a.id.as_deref(), &a.path, "user_mug")?;
    let out = a.out.clone().unwrap_or_else(|| a.assets.join("mugs"));
    // Registered only when the mug goes into the assets folder's own `mugs/`.
    let index_path = a.assets.join("index.json");
    let register = out == a.assets.join("mugs");
    let mut index: Option<Index> = None;
    if register {
        let text = std::fs::read_to_string(&index_path).with_context(|| {
            format!(
                "reading {} (point --assets at a folder made by `lhgd assets`, or give --out to write the mug elsewhere)",
                index_path.display()
            )
        })?;
        let idx: Index =
            serde_json::from_str(&text).with_context(|| format!("parsing {}", index_path.display()))?;
        if idx.format != ASSET_FORMAT {
            bail!(
                "{}: asset format {} (this build reads {ASSET_FORMAT})",
                index_path.display(),
                idx.format
            );
        }
        if let Some(e) = idx.mugs.iter().find(|e| e.id == id) {
            if e.split != MugSplit::User {
                bail!(
                    "mug id `{id}` is a shipped {} mug of {}; choose another --id",
                    e.split.name(),
                    index_path.display()
                );
            }
            if !a.force {
                bail!(
                    "mug id `{id}` is already in {}; choose another --id, or pass --force to replace it",
                    index_path.display()
                );
            }
        }
        index = Some(idx);
    }
    let opts = ImportOptions {
        units: match a.units {
            UnitsArg::Auto => Units::Auto,
            UnitsArg::M => Units::Metres,
            UnitsArg::Cm => Units::Centimetres,
            UnitsArg::Mm => Units::Millimetres,
        },
        up: match a.up {
            UpArg::Auto => UpAxis::Auto,
            UpArg::Y => UpAxis::Y,
            UpArg::Z => UpAxis::Z,
        },
        mass: a.mass,
        ..ImportOptions::new(&id)
    };
    if let Some(m) = a.mass
        && !(m.is_finite() && m > 0.0 && m < 10.0)
    {
        bail!("--mass {m}: give the mug's mass in kg (0 < mass < 10)");
    }
    let spinner = ProgressBar::new_spinner();
    spinner.set_style(ProgressStyle::with_template("{spinner} {msg} {elapsed}").expect("static template"));
    spinner.set_message(format!(
        "importing {} (frame, handle, convex decomposition)",
        a.path.display()
    ));
    spinner.enable_steady_tick(Duration::from_millis(120));
    let imported = super::without_panic_messages(|| import_mug(&a.path, &opts));
    spinner.finish_and_clear();
    let imported = imported?;
    let files = imported
        .mug
        .write(&out)
        .with_context(|| format!("writing the mug to {}", out.display()))?;
    if let Some(mut idx) = index {
        idx.mugs.retain(|e| e.id != id);
        idx.mugs.push(IndexEntry {
            id: id.clone(),
            split: MugSplit::User,
        });
        let mut text = serde_json::to_string_pretty(&idx).expect("index serialises");
        text.push('\n');
        std::fs::write(&index_path, text).with_context(|| format!("writing {}", index_path.display()))?;
    }
    let mut s = format!("imported {} as mug `{id}`:\n", a.path.display());
    for line in &imported.report {
        s.push_str(&format!("  - {line}\n"));
    }
    s.push_str(&format!(
        "wrote {}\n",
        files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    ));
    if register {
        s.push_str(&format!(
            "registered in {}; next: `lhgd plan --mug {id}`, or in the daemon's config `known_mugs = [\"{id}\"]`\n",
            index_path.display()
        ));
    } else {
        s.push_str(&format!(
            "not registered in an index: name it by path in the daemon's config, `known_mugs = [\"{}\"]` (relative to the config file)\n",
            files[1].display()
        ));
    }
    Ok(s)
}
