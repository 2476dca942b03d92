//! A whole asset folder: generation of the standard set from a seed, the
//! `index.json` that lists it, and lookup by id.
//!
//! Layout: `index.json`, `mugs/<id>.{obj,json}`, `racks/<id>.{obj,json}`.

use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::scene::SceneError;
use crate::scene::asset::{ASSET_FORMAT, Mug, Rack, write_file};
use crate::scene::mug::{HandleShape, MugRegion, MugSplit};
use crate::scene::rack::standard_racks;
use crate::scene::rack_family::{RackSplit, family_rack};

/// The committed library: a broad family of training mugs, unseen instances
/// of that family (≥ 20), and out-of-family mugs (≥ 5), all procedural.
pub const DEFAULT_TRAIN_MUGS: usize = 200;
pub const DEFAULT_UNSEEN_MUGS: usize = 24;
pub const DEFAULT_OUT_OF_FAMILY_MUGS: usize = 6;
/// Default generator seed of the committed `assets/`.
pub const DEFAULT_SEED: u64 = 2024;

/// RNG stream offsets of the held-out splits, so adding training mugs never
/// changes them (and no two splits share a stream).
const UNSEEN_STREAM: u64 = 1 << 32;
const OUT_OF_FAMILY_STREAM: u64 = 2 << 32;
/// Draws per mug before giving up on a handle that admits the thickest rod.
const MAX_DRAWS: usize = 16;

/// `index.json`: what the folder holds and how it was made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Index {
    pub format: u32,
    pub seed: u64,
    pub mugs: Vec<IndexEntry>,
    /// The paper's racks, loaded with the library.
    pub racks: Vec<String>,
    /// The broad rack family (issue #18), loaded on demand
    /// ([`AssetLibrary::load_family`]): a daemon serving the paper's racks
    /// should not build a hundred racks' grids at start.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub family_racks: Vec<RackEntry>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RackEntry {
    pub id: String,
    pub split: RackSplit,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IndexEntry {
    pub id: String,
    pub split: MugSplit,
}

/// All assets of a folder, loaded and ready for queries.
#[derive(Debug, Clone)]
pub struct AssetLibrary {
    pub root: PathBuf,
    pub seed: u64,
    pub mugs: Vec<Mug>,
    /// The paper's racks.
    pub racks: Vec<Rack>,
    /// The rack family's index entries (ids and splits; not loaded).
    pub family: Vec<RackEntry>,
    /// Family racks generated in memory ([`AssetLibrary::with_family`]) and
    /// not yet written: [`AssetLibrary::write`] writes them.
    pub generated_family: Vec<Rack>,
}

/// The committed rack family: training racks, unseen instances (≥ 10) and
/// out-of-family racks.
pub const DEFAULT_TRAIN_RACKS: usize = 120;
pub const DEFAULT_UNSEEN_RACKS: usize = 12;
pub const DEFAULT_OUT_OF_FAMILY_RACKS: usize = 6;

/// Id of the `i`-th mug of a split.
pub fn mug_id(split: MugSplit, i: usize) -> String {
    match split {
        MugSplit::Train => format!("mug_train_{i:03}"),
        MugSplit::Unseen => format!("mug_unseen_{i:03}"),
        MugSplit::OutOfFamily => format!("mug_ood_{i:03}"),
        MugSplit::User => format!("mug_user_{i:03}"),
    }
}

/// Generate one procedural mug of a split. Each mug has its own RNG stream of
/// the seed, so mug `i` is the same whatever the number of mugs generated.
/// Parameters are redrawn (from the same stream) until the handle opening
/// admits the thickest rod, so every mug is hangable on every hook.
pub fn generate_mug(seed: u64, split: MugSplit, i: usize) -> Result<Mug, SceneError> {
    let (region, stream) = match split {
        MugSplit::Unseen => (&MugRegion::FAMILY, UNSEEN_STREAM + i as u64),
        MugSplit::OutOfFamily => (
            &MugRegion::OUT_OF_FAMILY[i % MugRegion::OUT_OF_FAMILY.len()],
            OUT_OF_FAMILY_STREAM + i as u64,
        ),
        _ => (&MugRegion::FAMILY, i as u64),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    let shape = HandleShape::ALL[i % HandleShape::ALL.len()];
    let mut last = None;
    for _ in 0..MAX_DRAWS {
        let params = region.sample(shape, &mut rng);
        let mug = Mug::generate(&mug_id(split, i), split, &params)?;
        if mug
            .meta
            .handle_opening
            .is_some_and(|o| o.clearance >= MIN_OPENING)
        {
            return Ok(mug);
        }
        last = Some(mug);
    }
    Ok(last.expect("MAX_DRAWS > 0"))
}

/// The opening every generated mug has at least (the 12 × 8 mm bar's 7.2 mm
/// bounding radius plus a margin).
pub const MIN_OPENING: crate::geometry::Real = 0.0075;

impl AssetLibrary {
    /// Generate the standard set in memory (no files), mugs in parallel
    /// (each from its own stream, so the result is the same on any thread count).
    pub fn generate(
        seed: u64,
        train: usize,
        unseen: usize,
        out_of_family: usize,
    ) -> Result<AssetLibrary, SceneError> {
        use rayon::prelude::*;
        let which: Vec<(MugSplit, usize)> = (0..train)
            .map(|i| (MugSplit::Train, i))
            .chain((0..unseen).map(|i| (MugSplit::Unseen, i)))
            .chain((0..out_of_family).map(|i| (MugSplit::OutOfFamily, i)))
            .collect();
        let mugs = which
            .par_iter()
            .map(|&(split, i)| generate_mug(seed, split, i))
            .collect::<Result<Vec<_>, _>>()?;
        let racks = standard_racks()
            .iter()
            .map(Rack::generate)
            .collect::<Result<Vec<_>, _>>()?;
        Ok(AssetLibrary {
            root: PathBuf::new(),
            seed,
            mugs,
            racks,
            family: Vec::new(),
            generated_family: Vec::new(),
        })
    }

    /// Add the rack family, generated from the library's seed (each rack from
    /// its own stream, in parallel).
    pub fn with_family(
        mut self,
        train: usize,
        unseen: usize,
        out_of_family: usize,
    ) -> Result<AssetLibrary, SceneError> {
        use rayon::prelude::*;
        let which: Vec<(RackSplit, usize)> = (0..train)
            .map(|i| (RackSplit::Train, i))
            .chain((0..unseen).map(|i| (RackSplit::Unseen, i)))
            .chain((0..out_of_family).map(|i| (RackSplit::OutOfFamily, i)))
            .collect();
        let seed = self.seed;
        let racks = which
            .par_iter()
            .map(|&(split, i)| Rack::generate_in(&family_rack(seed, split, i), split))
            .collect::<Result<Vec<_>, _>>()?;
        self.family = racks
            .iter()
            .map(|r| RackEntry {
                id: r.meta.id.clone(),
                split: r.meta.split,
            })
            .collect();
        self.generated_family = racks;
        Ok(self)
    }

    /// The family racks of the given splits, loaded from the library's folder
    /// (or the ones generated in memory), in index order.
    pub fn load_family(&self, splits: &[RackSplit]) -> Result<Vec<Rack>, SceneError> {
        use rayon::prelude::*;
        if !self.generated_family.is_empty() {
            return Ok(self
                .generated_family
                .iter()
                .filter(|r| splits.contains(&r.meta.split))
                .cloned()
                .collect());
        }
        self.family
            .iter()
            .filter(|e| splits.contains(&e.split))
            .collect::<Vec<_>>()
            .par_iter()
            .map(|e| Rack::load(&self.root.join("racks").join(format!("{}.json", e.id))))
            .collect()
    }

    /// A rack of the family by id, loaded from the library's folder, or an
    /// error listing the paper's and the family's ids.
    pub fn load_family_rack(&self, id: &str) -> Result<Rack, SceneError> {
        match self.family.iter().find(|e| e.id == id) {
            Some(e) => {
                if let Some(r) = self.generated_family.iter().find(|r| r.meta.id == id) {
                    return Ok(r.clone());
                }
                Rack::load(&self.root.join("racks").join(format!("{}.json", e.id)))
            }
            None => Err(SceneError::UnknownAsset {
                kind: "rack",
                id: id.into(),
                valid: self
                    .racks
                    .iter()
                    .map(|r| r.meta.id.clone())
                    .chain(self.family.iter().map(|e| e.id.clone()))
                    .collect(),
            }),
        }
    }

    /// Write every asset and `index.json` under `root`. Returns the files written.
    pub fn write(&self, root: &Path) -> Result<Vec<PathBuf>, SceneError> {
        let mut files = Vec::new();
        for m in &self.mugs {
            files.extend(m.write(&root.join("mugs"))?);
        }
        for r in self.racks.iter().chain(&self.generated_family) {
            files.extend(r.write(&root.join("racks"))?);
        }
        let index = Index {
            format: ASSET_FORMAT,
            seed: self.seed,
            mugs: self
                .mugs
                .iter()
                .map(|m| IndexEntry {
                    id: m.meta.id.clone(),
                    split: m.meta.split,
                })
                .collect(),
            racks: self.racks.iter().map(|r| r.meta.id.clone()).collect(),
            family_racks: self.family.clone(),
        };
        let path = root.join("index.json");
        let mut text = serde_json::to_string_pretty(&index).expect("index serialises");
        text.push('\n');
        write_file(&path, text.as_bytes())?;
        files.push(path);
        Ok(files)
    }

    /// Load a folder written by [`AssetLibrary::write`].
    pub fn load(root: &Path) -> Result<AssetLibrary, SceneError> {
        let index_path = root.join("index.json");
        let text = std::fs::read_to_string(&index_path).map_err(|source| match source.kind() {
            std::io::ErrorKind::NotFound => SceneError::MissingFile {
                path: index_path.clone(),
                hint: "point --assets at a folder made by `lhgd assets --out <dir>`",
            },
            _ => SceneError::Io {
                path: index_path.clone(),
                source,
            },
        })?;
        let index: Index = serde_json::from_str(&text).map_err(|e| SceneError::Json {
            path: index_path.clone(),
            message: e.to_string(),
        })?;
        if index.format != ASSET_FORMAT {
            return Err(SceneError::Format {
                path: index_path,
                found: index.format,
                expected: ASSET_FORMAT,
            });
        }
        // In parallel: a library holds hundreds of mugs, each a mesh, a solid,
        // a voxel grid and a ray-casting BVH to build; the few racks are the
        // costliest assets (fine voxel grids, surface chunks), so they go in
        // the same pool rather than serially after the mugs. Each asset is
        // built alone, so the result does not depend on the schedule.
        use rayon::prelude::*;
        let (mugs, racks) = rayon::join(
            || {
                index
                    .mugs
                    .par_iter()
                    .map(|e| Mug::load(&root.join("mugs").join(format!("{}.json", e.id))))
                    .collect::<Result<Vec<_>, _>>()
            },
            || {
                index
                    .racks
                    .par_iter()
                    .map(|id| Rack::load(&root.join("racks").join(format!("{id}.json"))))
                    .collect::<Result<Vec<_>, _>>()
            },
        );
        let (mugs, racks) = (mugs?, racks?);
        Ok(AssetLibrary {
            root: root.to_path_buf(),
            seed: index.seed,
            mugs,
            racks,
            family: index.family_racks,
            generated_family: Vec::new(),
        })
    }

    /// The mug with this id, or an error listing the valid ones.
    pub fn mug(&self, id: &str) -> Result<&Mug, SceneError> {
        self.mugs
            .iter()
            .find(|m| m.meta.id == id)
            .ok_or_else(|| SceneError::UnknownAsset {
                kind: "mug",
                id: id.into(),
                valid: self.mugs.iter().map(|m| m.meta.id.clone()).collect(),
            })
    }

    /// The rack with this id, or an error listing the valid ones.
    pub fn rack(&self, id: &str) -> Result<&Rack, SceneError> {
        self.racks
            .iter()
            .find(|r| r.meta.id == id)
            .ok_or_else(|| SceneError::UnknownAsset {
                kind: "rack",
                id: id.into(),
                valid: self.racks.iter().map(|r| r.meta.id.clone()).collect(),
            })
    }

    /// Mugs of one split.
    pub fn split(&self, split: MugSplit) -> impl Iterator<Item = &Mug> {
        self.mugs.iter().filter(move |m| m.meta.split == split)
    }
}
