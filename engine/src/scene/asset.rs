//! The on-disk asset format and the loaded, query-ready assets.
//!
//! Each asset is two files in one folder: `<id>.obj` (the watertight mesh, for
//! sampling clouds and for people to look at) and `<id>.json` (parameters,
//! labels, the handle loop or hook centrelines, and the convex parts as explicit
//! hull points). Coordinates are rounded to micrometres before they are written,
//! so what a loader reads back is exactly what the generator held.

use std::path::{Path, PathBuf};

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::geometry::{Real, Vec3};
use crate::scene::SceneError;
use crate::scene::mesh::TriMesh;
use crate::scene::mug::{MugParams, MugSplit};
use crate::scene::rack::{RackParams, Section};
use crate::scene::rack_family::RackSplit;
use crate::scene::sensor::RayMesh;
use crate::scene::solid::{ConvexPart, Solid, VoxelGrid};

/// Version of the JSON metadata layout. Bump on any incompatible change.
pub const ASSET_FORMAT: u32 = 1;
/// Voxel cell size for volume queries (DESIGN §7: ≈2 mm).
pub const VOXEL_CELL: Real = 0.002;

pub(crate) type P3 = [Real; 3];

pub(crate) fn round_um(x: Real) -> Real {
    let r = (x as f64 * 1e6).round() / 1e6;
    if r == 0.0 { 0.0 } else { r as Real }
}

pub(crate) fn to_p3(v: Vec3) -> P3 {
    [round_um(v.x), round_um(v.y), round_um(v.z)]
}

pub(crate) fn to_vec(p: &P3) -> Vec3 {
    Vec3::new(p[0], p[1], p[2])
}

pub(crate) fn round_mesh(mesh: &TriMesh) -> TriMesh {
    TriMesh {
        vertices: mesh.vertices.iter().map(|&v| to_vec(&to_p3(v))).collect(),
        triangles: mesh.triangles.clone(),
    }
}

/// The largest free disk inside the handle loop: where a rod threads best.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HandleOpening {
    /// Centre of the opening, mug frame.
    pub centre: P3,
    /// Distance from the centre to the nearest mug material (m).
    pub clearance: Real,
}

/// Metadata of a mug (`<id>.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MugMeta {
    pub format: u32,
    pub id: String,
    pub split: MugSplit,
    /// Mesh file name, relative to the JSON file.
    pub mesh: String,
    /// Generator parameters (absent for a user's mug).
    pub params: Option<MugParams>,
    pub mass: Real,
    /// The closed curve through the handle and the body wall (mug frame).
    /// Empty only for a user's mug imported without one.
    pub handle_loop: Vec<P3>,
    /// Absent when there is no handle loop.
    pub handle_opening: Option<HandleOpening>,
    /// Convex parts, each as the points of its hull (mug frame).
    pub parts: Vec<Vec<P3>>,
}

/// One hook of a rack, as stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HookMeta {
    pub label: String,
    /// Names the rack's owner gave the hook ("blue"), which instructions may use.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub names: Vec<String>,
    /// From the post surface to the tip (rack frame).
    pub centreline: Vec<P3>,
    pub section: Section,
}

/// Metadata of a rack (`<id>.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RackMeta {
    pub format: u32,
    pub id: String,
    pub mesh: String,
    /// The generator's parameters; absent for a user's imported mesh.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params: Option<RackParams>,
    /// Horizontal direction from the rack toward a viewer at its front (what
    /// "left" and "right" are seen from), when given at import; a generated
    /// rack's front follows from its mount ([`Rack::right`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub front: Option<P3>,
    /// Which set the rack belongs to (absent: one of the paper's racks).
    #[serde(default, skip_serializing_if = "RackSplit::is_paper")]
    pub split: RackSplit,
    pub hooks: Vec<HookMeta>,
    pub parts: Vec<Vec<P3>>,
}

/// The handle loop with its best-fit plane, for crossing tests.
#[derive(Debug, Clone)]
pub struct HandleLoop {
    pub points: Vec<Vec3>,
    pub origin: Vec3,
    pub normal: Vec3,
    u: Vec3,
    v: Vec3,
    polygon: Vec<(Real, Real)>,
}

impl HandleLoop {
    /// Fit the loop's plane (Newell's normal through the centroid).
    pub fn new(points: Vec<Vec3>) -> HandleLoop {
        let n = points.len();
        let origin = points.iter().copied().sum::<Vec3>() / n as Real;
        let mut normal = Vec3::ZERO;
        for i in 0..n {
            let a = points[i] - origin;
            let b = points[(i + 1) % n] - origin;
            normal += a.cross(b);
        }
        let normal = normal.normalize_or(Vec3::Y);
        let u = (points[0] - origin)
            .reject_from_normalized(normal)
            .normalize_or(normal.any_orthonormal_vector());
        let v = normal.cross(u);
        let polygon = points
            .iter()
            .map(|&p| ((p - origin).dot(u), (p - origin).dot(v)))
            .collect();
        HandleLoop {
            points,
            origin,
            normal,
            u,
            v,
            polygon,
        }
    }

    /// Where the segment `a → b` (mug frame) crosses the loop's plane inside the loop.
    pub fn crossing(&self, a: Vec3, b: Vec3) -> Option<Vec3> {
        let da = (a - self.origin).dot(self.normal);
        let db = (b - self.origin).dot(self.normal);
        if (da > 0.0) == (db > 0.0) || da == db {
            return None;
        }
        let t = da / (da - db);
        let p = a + (b - a) * t;
        let q = ((p - self.origin).dot(self.u), (p - self.origin).dot(self.v));
        point_in_polygon(q, &self.polygon).then_some(p)
    }
}

/// Even–odd point-in-polygon test.
fn point_in_polygon((x, y): (Real, Real), poly: &[(Real, Real)]) -> bool {
    let mut inside = false;
    let n = poly.len();
    for i in 0..n {
        let (xi, yi) = poly[i];
        let (xj, yj) = poly[(i + n - 1) % n];
        if (yi > y) != (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi {
            inside = !inside;
        }
    }
    inside
}

/// A mug ready for queries: mesh, solid, voxels, handle loop.
#[derive(Debug, Clone)]
pub struct Mug {
    pub meta: MugMeta,
    pub mesh: TriMesh,
    pub solid: Solid,
    pub voxels: VoxelGrid,
    /// `None` only for a user's mug imported without a handle loop.
    pub handle: Option<HandleLoop>,
    /// The mesh's ray-casting BVH, built once: what a depth camera sees of it
    /// ([`crate::scene::sensor`]). Shared, since clones of a mug share a mesh.
    pub rays: std::sync::Arc<RayMesh>,
}

/// A hook ready for queries.
#[derive(Debug, Clone)]
pub struct Hook {
    pub label: String,
    pub centreline: Vec<Vec3>,
    pub section: Section,
}

impl Hook {
    /// Point and unit tangent at arc-length fraction `s ∈ [0, 1]` from the post.
    pub fn point_at(&self, s: Real) -> (Vec3, Vec3) {
        let lengths: Vec<Real> = self.centreline.windows(2).map(|w| w[0].distance(w[1])).collect();
        let total: Real = lengths.iter().sum();
        let mut target = s.clamp(0.0, 1.0) * total;
        for (i, &l) in lengths.iter().enumerate() {
            if target <= l || i + 1 == lengths.len() {
                let a = self.centreline[i];
                let b = self.centreline[i + 1];
                let t = if l > 0.0 { (target / l).min(1.0) } else { 0.0 };
                return (a + (b - a) * t, (b - a).normalize());
            }
            target -= l;
        }
        unreachable!("a hook centreline has at least one segment")
    }

    /// Centreline length (m).
    pub fn length(&self) -> Real {
        self.centreline.windows(2).map(|w| w[0].distance(w[1])).sum()
    }
}

/// A rack ready for queries.
#[derive(Debug, Clone)]
pub struct Rack {
    pub meta: RackMeta,
    pub mesh: TriMesh,
    pub solid: Solid,
    pub voxels: VoxelGrid,
    pub hooks: Vec<Hook>,
    /// Surface samples of the convex parts, at most [`RACK_SURFACE_SPACING`]
    /// apart, grouped into chunks of [`SURFACE_CHUNK`]-sized cells: what an
    /// unknown mug's completed model is tested against ([`crate::completion`]).
    pub surface: Vec<SurfaceChunk>,
    /// The chunks of `surface` by where their centres lie, so that a test
    /// can skip the chunks far from a box without visiting each.
    pub surface_grid: ChunkGrid,
}

/// Edge of the cells that group a rack's surface samples (m): a test visits
/// only the chunks near the mug.
pub const SURFACE_CHUNK: Real = 0.008;

pub const RACK_SURFACE_SPACING: Real = 0.0012;

/// Rack-frame surface samples in one cell, with their bounding sphere.
#[derive(Debug, Clone)]
pub struct SurfaceChunk {
    pub centre: Vec3,
    pub radius: Real,
    pub points: Vec<Vec3>,
}

/// Edge of [`ChunkGrid`]'s cells (m): a few chunks across.
const CHUNK_GRID_CELL: Real = 0.024;

/// An index of a rack's surface chunks by the cell of a uniform grid their
/// centre lies in (compressed rows: the chunks of cell `c` are
/// `ids[start[c]..start[c + 1]]`).
#[derive(Debug, Clone, Default)]
pub struct ChunkGrid {
    lo: Vec3,
    dims: [usize; 3],
    start: Vec<u32>,
    ids: Vec<u32>,
    /// The largest chunk radius: a chunk whose centre is farther than this
    /// from a box has no sample in it.
    reach: Real,
    chunks: usize,
}

impl ChunkGrid {
    fn of(chunks: &[SurfaceChunk]) -> ChunkGrid {
        if chunks.is_empty() {
            return ChunkGrid::default();
        }
        let (lo, hi) = chunks.iter().fold(
            (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY)),
            |(lo, hi), c| (lo.min(c.centre), hi.max(c.centre)),
        );
        let dims = ((hi - lo) / CHUNK_GRID_CELL)
            .floor()
            .to_array()
            .map(|d| d as usize + 1);
        let mut cells: Vec<Vec<u32>> = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
        for (i, c) in chunks.iter().enumerate() {
            let [x, y, z] = Self::cell_of(lo, dims, c.centre);
            cells[(z * dims[1] + y) * dims[0] + x].push(i as u32);
        }
        let mut start = Vec::with_capacity(cells.len() + 1);
        start.push(0);
        let mut ids = Vec::with_capacity(chunks.len());
        for c in cells {
            ids.extend(c);
            start.push(ids.len() as u32);
        }
        ChunkGrid {
            lo,
            dims,
            start,
            ids,
            reach: chunks.iter().map(|c| c.radius).fold(0.0, Real::max),
            chunks: chunks.len(),
        }
    }

    fn cell_of(lo: Vec3, dims: [usize; 3], p: Vec3) -> [usize; 3] {
        let c = ((p - lo) / CHUNK_GRID_CELL).floor().to_array();
        std::array::from_fn(|a| (c[a].max(0.0) as usize).min(dims[a] - 1))
    }

    /// One bit per chunk (`bits[i / 64] >> (i % 64) & 1`), set for every
    /// chunk with a sample that can lie in the box `(centre, half)` (rack
    /// frame) widened by `slack`, and for some others near it.
    pub fn near_box(&self, centre: Vec3, half: Vec3, slack: Real, bits: &mut Vec<u64>) {
        bits.clear();
        bits.resize(self.chunks.div_ceil(64), 0);
        if self.ids.is_empty() {
            return;
        }
        let grow = half + Vec3::splat(self.reach + slack);
        let (a, b) = (centre - grow, centre + grow);
        if !(a.is_finite() && b.is_finite()) {
            // A box of no place decides nothing: every chunk is visited.
            bits.fill(u64::MAX);
            return;
        }
        let top = self.lo + Vec3::from(self.dims.map(|d| d as Real * CHUNK_GRID_CELL));
        if a.cmpgt(top).any() || b.cmplt(self.lo).any() {
            return;
        }
        let (c0, c1) = (
            Self::cell_of(self.lo, self.dims, a),
            Self::cell_of(self.lo, self.dims, b),
        );
        for z in c0[2]..=c1[2] {
            for y in c0[1]..=c1[1] {
                let row = (z * self.dims[1] + y) * self.dims[0];
                let (s, e) = (
                    self.start[row + c0[0]] as usize,
                    self.start[row + c1[0] + 1] as usize,
                );
                for &i in &self.ids[s..e] {
                    bits[i as usize / 64] |= 1 << (i % 64);
                }
            }
        }
    }
}

/// The parts' surface samples grouped by cell (deterministic order).
fn surface_chunks(solid: &Solid) -> Vec<SurfaceChunk> {
    let mut cells: std::collections::BTreeMap<(i32, i32, i32), Vec<Vec3>> = Default::default();
    for part in &solid.parts {
        for p in part.surface_samples(RACK_SURFACE_SPACING) {
            let c = (p / SURFACE_CHUNK).floor();
            cells
                .entry((c.x as i32, c.y as i32, c.z as i32))
                .or_default()
                .push(p);
        }
    }
    cells
        .into_values()
        .map(|points| {
            let (lo, hi) = points.iter().fold(
                (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY)),
                |(lo, hi), &p| (lo.min(p), hi.max(p)),
            );
            let centre = (lo + hi) * 0.5;
            let radius = points.iter().map(|p| p.distance(centre)).fold(0.0, Real::max);
            SurfaceChunk {
                centre,
                radius,
                points,
            }
        })
        .collect()
}

fn build_solid(parts: &[Vec<P3>], path: &Path) -> Result<Solid, SceneError> {
    let parts = parts
        .iter()
        .enumerate()
        .map(|(index, pts)| {
            let pts: Vec<Vec3> = pts.iter().map(to_vec).collect();
            ConvexPart::from_points(&pts).ok_or(SceneError::DegeneratePart {
                path: path.to_path_buf(),
                index,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Solid { parts })
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, SceneError> {
    let text = std::fs::read_to_string(path).map_err(|source| {
        if source.kind() == std::io::ErrorKind::NotFound {
            SceneError::MissingFile {
                path: path.to_path_buf(),
                hint: "regenerate the procedural assets with `lhgd assets --out assets/`",
            }
        } else {
            SceneError::Io {
                path: path.to_path_buf(),
                source,
            }
        }
    })?;
    // Check the format version first, so an old file gets the version message
    // rather than a confusing missing-field one.
    if let Ok(v) = serde_json::from_str::<serde_json::Value>(&text)
        && let Some(found) = v.get("format").and_then(|f| f.as_u64())
        && found as u32 != ASSET_FORMAT
    {
        return Err(SceneError::Format {
            path: path.to_path_buf(),
            found: found as u32,
            expected: ASSET_FORMAT,
        });
    }
    serde_json::from_str(&text).map_err(|e| SceneError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn load_mesh_beside(json: &Path, file: &str) -> Result<TriMesh, SceneError> {
    let path = json.parent().unwrap_or(Path::new(".")).join(file);
    let mesh = TriMesh::load_obj(&path)?;
    check_watertight(&mesh, &path)?;
    Ok(mesh)
}

fn check_watertight(mesh: &TriMesh, path: &Path) -> Result<(), SceneError> {
    let c = mesh.closure();
    if c.is_watertight() {
        Ok(())
    } else {
        Err(SceneError::NotWatertight {
            path: path.to_path_buf(),
            open_edges: c.open_edges,
            non_manifold_edges: c.non_manifold_edges,
        })
    }
}

/// The centre of the largest free disk inside the loop, searched on a grid in
/// the loop plane and refined; clearance is the distance to the solid (its
/// face-plane lower bound, so the reported clearance is conservative).
pub(crate) fn find_opening(handle: &HandleLoop, solid: &Solid) -> HandleOpening {
    let clearance = |p: Vec3| -> Real {
        solid
            .parts
            .iter()
            .map(|part| part.outside_distance(p))
            .fold(Real::INFINITY, Real::min)
    };
    let (mut lo, mut hi) = (
        (Real::INFINITY, Real::INFINITY),
        (Real::NEG_INFINITY, Real::NEG_INFINITY),
    );
    for &(x, y) in &handle.polygon {
        lo = (lo.0.min(x), lo.1.min(y));
        hi = (hi.0.max(x), hi.1.max(y));
    }
    let at = |x: Real, y: Real| handle.origin + handle.u * x + handle.v * y;
    let mut best = (handle.origin, Real::NEG_INFINITY);
    let search = |cx: (Real, Real), half: (Real, Real), step: Real, best: &mut (Vec3, Real)| {
        let nx = (2.0 * half.0 / step).ceil() as i32;
        let ny = (2.0 * half.1 / step).ceil() as i32;
        for i in 0..=nx {
            for j in 0..=ny {
                let x = cx.0 - half.0 + i as Real * step;
                let y = cx.1 - half.1 + j as Real * step;
                if !point_in_polygon((x, y), &handle.polygon) {
                    continue;
                }
                let p = at(x, y);
                let c = clearance(p);
                if c > best.1 {
                    *best = (p, c);
                }
            }
        }
    };
    let centre = (0.5 * (lo.0 + hi.0), 0.5 * (lo.1 + hi.1));
    let half = (0.5 * (hi.0 - lo.0), 0.5 * (hi.1 - lo.1));
    search(centre, half, 0.001, &mut best);
    let rel = best.0 - handle.origin;
    search(
        (rel.dot(handle.u), rel.dot(handle.v)),
        (0.001, 0.001),
        0.0001,
        &mut best,
    );
    HandleOpening {
        centre: to_p3(best.0),
        clearance: round_um(best.1.max(0.0)),
    }
}

impl Mug {
    /// Generate a procedural mug (rounded exactly as it will be stored).
    pub fn generate(id: &str, split: MugSplit, params: &MugParams) -> Result<Mug, SceneError> {
        let g = params.build();
        let meta = MugMeta {
            format: ASSET_FORMAT,
            id: id.into(),
            split,
            mesh: format!("{id}.obj"),
            params: Some(params.clone()),
            mass: params.mass,
            handle_loop: g.handle_loop.iter().map(|&p| to_p3(p)).collect(),
            handle_opening: None,
            parts: g
                .part_points
                .iter()
                .map(|pts| pts.iter().map(|&p| to_p3(p)).collect())
                .collect(),
        };
        let mut mug = Mug::from_meta(meta, round_mesh(&g.mesh), Path::new(id))?;
        mug.meta.handle_opening = mug.handle.as_ref().map(|h| find_opening(h, &mug.solid));
        Ok(mug)
    }

    pub(crate) fn from_meta(meta: MugMeta, mesh: TriMesh, path: &Path) -> Result<Mug, SceneError> {
        let optional = meta.split == MugSplit::User && meta.handle_loop.is_empty();
        if !optional && meta.handle_loop.len() < 3 {
            return Err(SceneError::BadHandleLoop {
                path: path.to_path_buf(),
                found: meta.handle_loop.len(),
            });
        }
        let solid = build_solid(&meta.parts, path)?;
        let voxels = solid.voxelize(VOXEL_CELL);
        let handle = (!optional).then(|| HandleLoop::new(meta.handle_loop.iter().map(to_vec).collect()));
        let rays = RayMesh::new(&mesh).map_err(|e| SceneError::Obj {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Ok(Mug {
            meta,
            mesh,
            solid,
            voxels,
            handle,
            rays: std::sync::Arc::new(rays),
        })
    }

    /// Load `<id>.json` and the mesh it names.
    pub fn load(json: &Path) -> Result<Mug, SceneError> {
        let meta: MugMeta = read_json(json)?;
        let mesh = load_mesh_beside(json, &meta.mesh)?;
        Mug::from_meta(meta, mesh, json)
    }

    /// Write `<id>.obj` and `<id>.json` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, SceneError> {
        let header = format!(
            "lhgd mug {} (generated; metadata in {}.json)",
            self.meta.id, self.meta.id
        );
        write_pair(dir, &self.meta.id, &self.mesh, &header, &self.meta)
    }

    /// The handle opening centre, mug frame (`None` without a handle loop).
    pub fn opening_centre(&self) -> Option<Vec3> {
        self.meta.handle_opening.map(|o| to_vec(&o.centre))
    }

    /// `n` surface points in the mug frame, area-weighted, seeded.
    pub fn sample_cloud<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Vec<Vec3> {
        self.mesh.sample_surface(n, rng)
    }
}

impl Rack {
    /// Generate a procedural rack (rounded exactly as it will be stored).
    pub fn generate(params: &RackParams) -> Result<Rack, SceneError> {
        Rack::generate_in(params, RackSplit::Paper)
    }

    /// Generate a procedural rack of a split.
    pub fn generate_in(params: &RackParams, split: RackSplit) -> Result<Rack, SceneError> {
        let g = params.build();
        let meta = RackMeta {
            format: ASSET_FORMAT,
            id: params.id.clone(),
            mesh: format!("{}.obj", params.id),
            params: Some(params.clone()),
            front: None,
            split,
            hooks: params
                .hooks
                .iter()
                .zip(&g.centrelines)
                .map(|(h, c)| HookMeta {
                    label: h.label.clone(),
                    names: Vec::new(),
                    centreline: c.iter().map(|&p| to_p3(p)).collect(),
                    section: h.section,
                })
                .collect(),
            parts: g
                .part_points
                .iter()
                .map(|pts| pts.iter().map(|&p| to_p3(p)).collect())
                .collect(),
        };
        Rack::from_meta(meta, round_mesh(&g.mesh), Path::new(&params.id))
    }

    pub(crate) fn from_meta(meta: RackMeta, mesh: TriMesh, path: &Path) -> Result<Rack, SceneError> {
        let solid = build_solid(&meta.parts, path)?;
        let voxels = solid.voxelize(VOXEL_CELL);
        let hooks = meta
            .hooks
            .iter()
            .map(|h| Hook {
                label: h.label.clone(),
                centreline: h.centreline.iter().map(to_vec).collect(),
                section: h.section,
            })
            .collect();
        let surface = surface_chunks(&solid);
        let surface_grid = ChunkGrid::of(&surface);
        Ok(Rack {
            meta,
            mesh,
            solid,
            voxels,
            hooks,
            surface,
            surface_grid,
        })
    }

    /// Load `<id>.json` and the mesh it names.
    pub fn load(json: &Path) -> Result<Rack, SceneError> {
        let meta: RackMeta = read_json(json)?;
        let mesh = load_mesh_beside(json, &meta.mesh)?;
        Rack::from_meta(meta, mesh, json)
    }

    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, SceneError> {
        let header = format!(
            "lhgd rack {} (generated; metadata in {}.json)",
            self.meta.id, self.meta.id
        );
        write_pair(dir, &self.meta.id, &self.mesh, &header, &self.meta)
    }

    /// The horizontal direction to a viewer's right when they stand at the
    /// rack's front (what "left" and "right" of an instruction mean): a wall
    /// rack's front is where its hooks point (+x), so right is +y; a standing
    /// rack's front is its −y side, so right is +x (the paper's hooks leave
    /// toward +x and −x: right and left).
    pub fn right(&self) -> Vec3 {
        if let Some(f) = &self.meta.front {
            let f = to_vec(f);
            return Vec3::new(-f.y, f.x, 0.0).normalize_or(Vec3::X);
        }
        match self.meta.params.as_ref().map(|p| p.mount) {
            Some(crate::scene::rack::Mount::Wall) => Vec3::Y,
            _ => Vec3::X,
        }
    }

    /// The owner's names of hook `i`.
    pub fn hook_names(&self, i: usize) -> &[String] {
        self.meta.hooks.get(i).map_or(&[], |h| h.names.as_slice())
    }

    /// Index of the hook with this label.
    pub fn hook_index(&self, label: &str) -> Option<usize> {
        self.hooks.iter().position(|h| h.label == label)
    }

    /// Surface cloud in the rack frame, area-weighted, seeded.
    pub fn sample_cloud<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Vec<Vec3> {
        self.mesh.sample_surface(n, rng)
    }
}

pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<(), SceneError> {
    std::fs::write(path, bytes).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn write_pair<T: Serialize>(
    dir: &Path,
    id: &str,
    mesh: &TriMesh,
    header: &str,
    meta: &T,
) -> Result<Vec<PathBuf>, SceneError> {
    std::fs::create_dir_all(dir).map_err(|source| SceneError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let obj = dir.join(format!("{id}.obj"));
    let json = dir.join(format!("{id}.json"));
    write_file(&obj, mesh.to_obj(header).as_bytes())?;
    let mut text = serde_json::to_string_pretty(meta).expect("asset metadata serialises");
    text.push('\n');
    write_file(&json, text.as_bytes())?;
    Ok(vec![obj, json])
}
