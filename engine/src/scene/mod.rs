//! Scene assets: procedural mugs and racks, their files, and the success test.
//!
//! - [`mesh`]: triangle meshes, OBJ, sampling, watertightness.
//! - [`sensor`]: one depth camera's view of a mesh (ray cast, self-occluded).
//! - [`solid`]: convex-part solids, exact overlap, voxel grids.
//! - [`mug`], [`rack`]: the procedural families (parameters → geometry).
//! - [`asset`]: the on-disk format (OBJ + JSON) and the loaded, query-ready assets.
//! - [`import`]: a user's own mug mesh (OBJ/STL, any units and up axis,
//!   overlapping shells, open rims) made into a mug asset.
//! - [`library`]: a whole `assets/` folder, looked up by id.
//! - [`success`]: "hook through handle" and "no overlap" (DESIGN §8), and
//!   hand-built hanging poses.

pub mod asset;
pub mod import;
pub mod library;
pub mod mesh;
pub mod mug;
pub mod rack;
pub mod rack_family;
pub mod rack_import;
pub mod sensor;
pub mod solid;
pub mod success;

use std::path::PathBuf;

pub use asset::{Hook, Mug, MugMeta, Rack, RackMeta};
pub use library::AssetLibrary;
pub use success::{HangSide, hang_pose, hook_through_handle, overlaps};

/// Everything that can go wrong reading or building assets. Each message names
/// the file and says how to fix it.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: file not found ({hint})")]
    MissingFile { path: PathBuf, hint: &'static str },
    #[error("{path}: cannot read: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "{path}: invalid asset metadata: {message} (regenerate with `lhgd assets --out assets/`, or add the field)"
    )]
    Json { path: PathBuf, message: String },
    #[error(
        "{path}: asset format {found} is not supported (this build reads format {expected}); regenerate with `lhgd assets`"
    )]
    Format {
        path: PathBuf,
        found: u32,
        expected: u32,
    },
    #[error("{path}: not a valid OBJ mesh: {message}")]
    Obj { path: PathBuf, message: String },
    #[error(
        "{path}: mesh is not watertight ({open_edges} open edges, {non_manifold_edges} non-manifold edges); close the holes and fix face orientation (e.g. Blender: Mesh ▸ Clean Up ▸ Fill Holes, then Recalculate Outside)"
    )]
    NotWatertight {
        path: PathBuf,
        open_edges: usize,
        non_manifold_edges: usize,
    },
    #[error("{path}: convex part {index} is degenerate (flat or fewer than 4 distinct points)")]
    DegeneratePart { path: PathBuf, index: usize },
    #[error("unknown {kind} `{id}`; valid ids: {}", valid.join(", "))]
    UnknownAsset {
        kind: &'static str,
        id: String,
        valid: Vec<String>,
    },
    #[error("{path}: handle loop must have at least 3 points, got {found}")]
    BadHandleLoop { path: PathBuf, found: usize },
}
