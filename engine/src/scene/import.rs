//! A user's own mug mesh made into a mug asset (`lhgd mug import`).
//!
//! The meshes people have are rarely clean: millimetres or centimetres instead
//! of metres, y-up instead of z-up, the handle pointing anywhere, a body and a
//! separately modelled handle that overlap, an open rim, STL instead of OBJ.
//! [`import_mug`] turns such a mesh into the canonical mug frame (DESIGN §3:
//! bottom centre at the origin, body axis +z, handle toward +x, handle loop in
//! y = 0) and builds everything a shipped mug has:
//!
//! 1. **Read** OBJ (`tobj`) or STL (`stl_io`), weld duplicate vertices.
//! 2. **Units**: given, or chosen so the largest extent is a mug's (4–40 cm).
//! 3. **Up axis**: given (y or z), or estimated.
//! 4. **Shells**: each connected shell must close; a shell with one hole is
//!    capped by a fan, one with two nested holes (a rim left open between the
//!    outer and inner wall) is bridged by a strip; anything else is an error.
//!    Overlapping shells are kept as they are: every consumer treats the mug
//!    as the union of its shells (the convex parts are decomposed per shell,
//!    the sensor keeps the first hit, the judge tests each shell).
//! 5. **Frame**: the pose estimator of the daemon ([`crate::estimate`]), run on
//!    a dense noise-free sample of the surface, gives axis, up and handle
//!    direction; with `--up` given the axis is that axis exactly.
//! 6. **Handle loop**: the y = 0 slice of the shells is rasterised at 0.25 mm;
//!    the largest free region enclosed by material on the handle's side is the
//!    opening, and the loop is its outline (star-shaped about its centre) grown
//!    1 mm into the tube.
//! 7. **Solid**: VHACD per shell with exact hulls of the covered triangles;
//!    if the parts close the opening below the rod's radius, the resolution is
//!    raised once, then it is an error.
//! 8. **Mass** from the enclosed volume (stoneware, 2.4 g/cm³) unless given.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::estimate::{EstimateError, estimate_mug_pose_of_surface};
use crate::geometry::{Pose, Real, Rot, Vec3, inverse, pose, rot_from_axes};
use crate::scene::SceneError;
use crate::scene::asset::{
    ASSET_FORMAT, HandleLoop, Mug, MugMeta, P3, find_opening, round_mesh, to_p3, to_vec,
};
use crate::scene::mesh::TriMesh;
use crate::scene::mug::MugSplit;

/// The length unit of the file's coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Units {
    /// Chosen from the mesh's size.
    Auto,
    Metres,
    Centimetres,
    Millimetres,
}

impl Units {
    pub(crate) fn scale(self) -> Option<Real> {
        match self {
            Units::Auto => None,
            Units::Metres => Some(1.0),
            Units::Centimetres => Some(0.01),
            Units::Millimetres => Some(0.001),
        }
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Units::Auto => "auto",
            Units::Metres => "m",
            Units::Centimetres => "cm",
            Units::Millimetres => "mm",
        }
    }
}

/// Which file axis points up the mug's body (from its bottom to its rim).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpAxis {
    /// Estimated from the shape.
    Auto,
    Y,
    Z,
}

/// Import settings.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    pub id: String,
    pub units: Units,
    pub up: UpAxis,
    /// kg; `None`: from the enclosed volume.
    pub mass: Option<Real>,
    /// VHACD voxel resolution of the first attempt (raised once if the
    /// decomposition closes the opening).
    pub vhacd_resolution: u32,
}

impl ImportOptions {
    pub fn new(id: &str) -> ImportOptions {
        ImportOptions {
            id: id.into(),
            units: Units::Auto,
            up: UpAxis::Auto,
            mass: None,
            vhacd_resolution: 96,
        }
    }
}

/// A mug is 4–40 cm across its largest extent.
const MUG_EXTENT: (Real, Real) = (0.04, 0.4);
/// The thinnest hook of the shipped racks is a 5 mm-radius rod: an opening
/// with less clearance cannot hang on any of them.
pub const THINNEST_HOOK_RADIUS: Real = 0.005;
/// Stoneware, kg/m³.
const DENSITY: Real = 2400.0;
/// A mug heavier than this from its volume is most likely a solid-filled
/// model (a rim closed over the cup); the report says so.
const PLAUSIBLE_MASS: Real = 1.2;
/// Raster cell of the handle-plane slice (m).
const SLICE_CELL: Real = 0.00025;
/// Surface points the frame is estimated from.
const FRAME_POINTS: usize = 20_000;

/// Why a mesh could not be imported. Each message names the file, what is
/// wrong and where, and what to do.
#[derive(Debug, thiserror::Error)]
pub enum ImportError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("{path}: cannot read {what}: {message}")]
    Read {
        path: PathBuf,
        what: &'static str,
        message: String,
    },
    #[error("{path}: unsupported mesh format `{ext}`; use .obj or .stl")]
    Format { path: PathBuf, ext: String },
    #[error(
        "{path}: the mesh's largest extent is {extent} file units; no unit makes that a mug (4–40 cm){hint}"
    )]
    AbsurdSize {
        path: PathBuf,
        extent: Real,
        hint: String,
    },
    #[error(
        "{path}: shell {shell} of {shells} is open ({loops} holes, {open_edges} open edges) and cannot be closed automatically (only one hole, or one open rim between two walls, is); close it in your modeller (e.g. Blender: Mesh ▸ Clean Up ▸ Fill Holes)"
    )]
    Open {
        path: PathBuf,
        shell: usize,
        shells: usize,
        loops: usize,
        open_edges: usize,
    },
    #[error(
        "{path}: shell {shell} has {edges} non-manifold edges (an edge shared by more than two faces, or faces facing opposite ways); fix the orientation (Blender: Mesh ▸ Normals ▸ Recalculate Outside)"
    )]
    NonManifold {
        path: PathBuf,
        shell: usize,
        edges: usize,
    },
    #[error("{path}: no mug frame found: {source}")]
    Frame {
        path: PathBuf,
        #[source]
        source: EstimateError,
    },
    #[error(
        "{path}: no handle opening found: {why}; a mug needs a closed handle loop to hang (a mesh whose handle touches the body nowhere, or has no hole, cannot)"
    )]
    NoHandle { path: PathBuf, why: String },
    #[error(
        "{path}: the handle opening has {found_mm:.1} mm clearance at {at}, less than the thinnest hook's {need_mm:.1} mm radius: it cannot hang on any rack"
    )]
    OpeningTooSmall {
        path: PathBuf,
        found_mm: Real,
        need_mm: Real,
        at: String,
    },
    #[error(
        "{path}: the convex decomposition closes the handle opening ({found_mm:.1} mm clearance left of {mesh_mm:.1} mm, at VHACD resolution {resolution}); the handle is too thin for the collision model"
    )]
    DecompositionClosesOpening {
        path: PathBuf,
        found_mm: Real,
        mesh_mm: Real,
        resolution: u32,
    },
    #[error(
        "{path}: the body's axis is {degrees:.0}° from the --up axis you gave; check --up (or use --up auto)"
    )]
    UpDisagrees { path: PathBuf, degrees: Real },
    #[error("{path}: {why} (VHACD resolution {resolution}); simplify or remesh the mesh and try again")]
    Decomposition {
        path: PathBuf,
        why: String,
        resolution: u32,
    },
}

/// What an import made and what it did to get there.
#[derive(Debug, Clone)]
pub struct Imported {
    pub mug: Mug,
    /// The rigid map from the file's (scaled, metres) frame to the mug frame.
    pub file_to_mug: Pose,
    /// The scale applied to the file's coordinates (1, 0.01 or 0.001).
    pub scale: Real,
    /// What was repaired or chosen, one line each, for the user to read.
    pub report: Vec<String>,
}

/// Read an OBJ or STL file as one welded triangle mesh (file units).
pub fn read_mesh(path: &Path) -> Result<TriMesh, ImportError> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "obj" => Ok(TriMesh::load_obj(path)?),
        "stl" => {
            let mut f = std::fs::File::open(path).map_err(|e| {
                if e.kind() == std::io::ErrorKind::NotFound {
                    ImportError::Scene(SceneError::MissingFile {
                        path: path.into(),
                        hint: "check the path",
                    })
                } else {
                    ImportError::Scene(SceneError::Io {
                        path: path.into(),
                        source: e,
                    })
                }
            })?;
            let stl = stl_io::read_stl(&mut f).map_err(|e| ImportError::Read {
                path: path.into(),
                what: "STL",
                message: e.to_string(),
            })?;
            let mesh = TriMesh {
                vertices: stl
                    .vertices
                    .iter()
                    .map(|v| Vec3::new(v.0[0], v.0[1], v.0[2]))
                    .collect(),
                triangles: stl.faces.iter().map(|f| f.vertices.map(|i| i as u32)).collect(),
            };
            if mesh.triangles.is_empty() {
                return Err(ImportError::Read {
                    path: path.into(),
                    what: "STL",
                    message: "the file holds no faces".into(),
                });
            }
            if mesh.vertices.iter().any(|v| !v.is_finite()) {
                return Err(ImportError::Read {
                    path: path.into(),
                    what: "STL",
                    message: "a vertex has a non-finite coordinate".into(),
                });
            }
            Ok(mesh.welded())
        }
        _ => Err(ImportError::Format {
            path: path.into(),
            ext,
        }),
    }
}

/// Import the mesh at `path` as a user mug (see the module docs).
pub fn import_mug(path: &Path, opts: &ImportOptions) -> Result<Imported, ImportError> {
    let raw = read_mesh(path)?;
    import_mesh(raw, path, opts)
}

/// [`import_mug`] on a mesh already read (`path` names it in messages).
pub fn import_mesh(raw: TriMesh, path: &Path, opts: &ImportOptions) -> Result<Imported, ImportError> {
    let mut report = Vec::new();
    // 2. Units.
    let (lo, hi) = raw.bounds();
    let extent = (hi - lo).max_element();
    let scale = match opts.units.scale() {
        Some(s) => {
            let e = extent * s;
            if !(MUG_EXTENT.0..=MUG_EXTENT.1).contains(&e) {
                return Err(ImportError::AbsurdSize {
                    path: path.into(),
                    extent,
                    hint: format!(" (with --units {} it is {:.1} cm)", opts.units.name(), e * 100.0),
                });
            }
            s
        }
        None => {
            let chosen = [(1.0, "m"), (0.01, "cm"), (0.001, "mm")]
                .into_iter()
                .find(|(s, _)| (MUG_EXTENT.0..=MUG_EXTENT.1).contains(&(extent * s)));
            let Some((s, name)) = chosen else {
                return Err(ImportError::AbsurdSize {
                    path: path.into(),
                    extent,
                    hint: "; give --units if the mug really is that size".into(),
                });
            };
            report.push(format!(
                "units: {name} (largest extent {extent:.4} file units = {:.1} cm)",
                extent * s * 100.0
            ));
            s
        }
    };
    // 3. Up axis: a y-up file is turned z-up (+90° about x: y → z).
    let up_turn = match opts.up {
        UpAxis::Y => Rot::from_rotation_x(std::f32::consts::FRAC_PI_2),
        UpAxis::Z | UpAxis::Auto => Rot::IDENTITY,
    };
    let mut scaled = TriMesh {
        vertices: raw.vertices.iter().map(|&v| up_turn * (v * scale)).collect(),
        triangles: raw.triangles.clone(),
    };
    // 4. Shells: each closed (or repaired) and facing outward. An open rim
    // first: without its faces the outer and the inner wall are two shells,
    // each with one hole, and a fan on each would fill the cup; bridged, they
    // are one shell again.
    let loops = boundary_loops(&scaled);
    if loops.len() == 2
        && let Some(how) = bridge_rim(&mut scaled, &loops)
    {
        report.push(how);
    }
    let mut shells = scaled.shells();
    let count = shells.len();
    for (i, shell) in shells.iter_mut().enumerate() {
        let c = shell.closure();
        if c.non_manifold_edges > 0 {
            return Err(ImportError::NonManifold {
                path: path.into(),
                shell: i + 1,
                edges: c.non_manifold_edges,
            });
        }
        if c.open_edges > 0 {
            let loops = boundary_loops(shell);
            let open = || ImportError::Open {
                path: path.into(),
                shell: i + 1,
                shells: count,
                loops: loops.len(),
                open_edges: c.open_edges,
            };
            let how = close_holes(shell, &loops).ok_or_else(open)?;
            if !shell.closure().is_watertight() {
                return Err(open());
            }
            report.push(format!("shell {} of {count}: {how}", i + 1));
        }
        if shell.signed_volume() < 0.0 {
            shell.flip();
            report.push(format!("shell {} of {count}: faces turned outward", i + 1));
        }
    }
    if count > 1 {
        report.push(format!(
            "{count} shells (e.g. a body and a handle modelled apart): kept as a union, each decomposed alone"
        ));
    }
    let mut joined = TriMesh::default();
    for s in &shells {
        joined.append(s);
    }
    // 5. Frame, from a dense noise-free sample of the surface.
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let cloud = joined.sample_surface(FRAME_POINTS, &mut rng);
    let estimated = estimate_mug_pose_of_surface(&cloud).map_err(|source| match source {
        EstimateError::NoHandle(why) => ImportError::NoHandle {
            path: path.into(),
            why,
        },
        other => ImportError::Frame {
            path: path.into(),
            source: other,
        },
    })?;
    let frame = match opts.up {
        UpAxis::Auto => estimated,
        UpAxis::Y | UpAxis::Z => {
            // The axis is the one given; only the handle direction and the
            // axis's position come from the estimate.
            let z_est = estimated.rotation * Vec3::Z;
            let degrees = z_est.dot(Vec3::Z).clamp(-1.0, 1.0).acos().to_degrees();
            if degrees > 20.0 {
                return Err(ImportError::UpDisagrees {
                    path: path.into(),
                    degrees,
                });
            }
            let x = (estimated.rotation * Vec3::X)
                .reject_from_normalized(Vec3::Z)
                .normalize_or(Vec3::X);
            let rot = rot_from_axes(x, Vec3::Z.cross(x), Vec3::Z);
            pose(rot, estimated.translation)
        }
    };
    let mut to_mug = inverse(&frame);
    // Refine on the exact surface: the axis through the outer wall's circles,
    // the bottom on z = 0, the handle's mean direction exactly +x.
    for _ in 0..3 {
        let local: Vec<Vec3> = cloud.iter().map(|&p| to_mug.transform_point(p)).collect();
        let (Some(low), Some(high)) = (
            outer_wall_centre(&local, 0.15, 0.45),
            outer_wall_centre(&local, 0.55, 0.85),
        ) else {
            break;
        };
        // The axis through the two centres, turned onto +z about the lower one.
        let axis = (high - low).normalize();
        let tilt = Rot::from_rotation_arc(axis, Vec3::Z);
        to_mug = pose(Rot::IDENTITY, Vec3::new(-low.x, -low.y, 0.0)) * pose(tilt, low - tilt * low) * to_mug;
    }
    let mesh = joined.transformed(&to_mug);
    let min_z = mesh.vertices.iter().map(|v| v.z).fold(Real::INFINITY, Real::min);
    let yaw = handle_yaw(&mesh);
    let fix = pose(Rot::from_rotation_z(-yaw), Vec3::ZERO) * pose(Rot::IDENTITY, Vec3::new(0.0, 0.0, -min_z));
    to_mug = fix * to_mug;
    let mesh = joined.transformed(&to_mug);
    let mesh = round_mesh(&mesh);
    let shells: Vec<TriMesh> = mesh.shells();
    let up_name = match opts.up {
        UpAxis::Auto => {
            let up_file = inverse(&to_mug).rotation * Vec3::Z;
            format!(
                "estimated (the body axis is {} in the file)",
                axis_words(up_turn.inverse() * up_file)
            )
        }
        UpAxis::Y => "y (given)".into(),
        UpAxis::Z => "z (given)".into(),
    };
    report.push(format!("up axis: {up_name}"));
    // 6. Handle loop from the y = 0 slice.
    let slice = Slice::new(&shells);
    let opening = slice.enclosed_opening().ok_or_else(|| ImportError::NoHandle {
        path: path.into(),
        why: "no free region enclosed by material in the handle's plane".into(),
    })?;
    if opening.clearance < THINNEST_HOOK_RADIUS {
        return Err(ImportError::OpeningTooSmall {
            path: path.into(),
            found_mm: opening.clearance * 1000.0,
            need_mm: THINNEST_HOOK_RADIUS * 1000.0,
            at: format!(
                "x = {:.1} mm, z = {:.1} mm",
                opening.centre.0 * 1000.0,
                opening.centre.1 * 1000.0
            ),
        });
    }
    let handle_loop: Vec<P3> = opening.outline.iter().map(|&p| to_p3(p)).collect();
    report.push(format!(
        "handle opening: {:.1} mm clearance at {:.1} mm from the axis, {:.1} mm above the bottom",
        opening.clearance * 1000.0,
        opening.centre.0 * 1000.0,
        opening.centre.1 * 1000.0
    ));
    // 7. Solid: per-shell VHACD, raised once if it closes the opening.
    let handle = HandleLoop::new(handle_loop.iter().map(to_vec).collect());
    let mut resolution = opts.vhacd_resolution;
    let (parts, found) = loop {
        // parry's decomposition can fail on a degenerate clipping hull; another
        // voxel grid (a slightly finer one) avoids that cut.
        let parts = match decompose(&shells, resolution) {
            Ok(d) => d,
            Err(_) => {
                resolution += 8;
                decompose(&shells, resolution).map_err(|why| ImportError::Decomposition {
                    path: path.into(),
                    why,
                    resolution,
                })?
            }
        };
        let found = find_opening(&handle, &parts.solid);
        let c = found.clearance;
        if c >= THINNEST_HOOK_RADIUS.min(opening.clearance - 0.001) {
            break (parts, found);
        }
        if resolution >= 2 * opts.vhacd_resolution {
            return Err(ImportError::DecompositionClosesOpening {
                path: path.into(),
                found_mm: c * 1000.0,
                mesh_mm: opening.clearance * 1000.0,
                resolution,
            });
        }
        resolution *= 2;
    };
    report.push(format!(
        "collision model: {} convex parts (VHACD resolution {resolution}), {:.1} mm of the opening's clearance kept{}",
        parts.points.len(),
        found.clearance * 1000.0,
        if parts.dropped > 0 {
            format!("; {} flat sliver parts dropped", parts.dropped)
        } else {
            String::new()
        }
    ));
    // 8. Mass.
    let volume: Real = shells.iter().map(|s| s.signed_volume()).sum();
    let mass = match opts.mass {
        Some(m) => m,
        None => {
            let m = volume * DENSITY;
            report.push(format!(
                "mass: {:.0} g from {:.0} cm³ of stoneware{}",
                m * 1000.0,
                volume * 1e6,
                if m > PLAUSIBLE_MASS {
                    " — heavy for a mug: the model is probably solid (a closed cup); give --mass"
                } else {
                    ""
                }
            ));
            m
        }
    };
    let meta = MugMeta {
        format: ASSET_FORMAT,
        id: opts.id.clone(),
        split: MugSplit::User,
        mesh: format!("{}.obj", opts.id),
        params: None,
        mass,
        handle_loop,
        handle_opening: None,
        parts: parts.points,
    };
    let mut mug = Mug::from_meta(meta, mesh, path)?;
    // The mug's solid is built from the same parts and its loop from the same
    // points, so the opening searched above is its opening.
    mug.meta.handle_opening = Some(found);
    Ok(Imported {
        mug,
        file_to_mug: to_mug * pose(up_turn, Vec3::ZERO),
        scale,
        report,
    })
}

/// Words for a file axis ("+y", "-z", or a direction).
fn axis_words(v: Vec3) -> String {
    for (a, n) in [(Vec3::X, "x"), (Vec3::Y, "y"), (Vec3::Z, "z")] {
        if v.dot(a) > 0.99 {
            return format!("+{n}");
        }
        if v.dot(a) < -0.99 {
            return format!("-{n}");
        }
    }
    format!("({:.2}, {:.2}, {:.2})", v.x, v.y, v.z)
}

/// Centre of the outer wall's circles (at the band's mean height), from
/// points of the body away from the handle (+x) between fractions `from` and
/// `to` of the height: per 4 mm band, the points within 1 mm of the band's
/// largest radius. `None` when too few points remain.
fn outer_wall_centre(points: &[Vec3], from: Real, to: Real) -> Option<Vec3> {
    let (lo, hi) = points
        .iter()
        .fold((Real::INFINITY, Real::NEG_INFINITY), |(a, b), p| {
            (a.min(p.z), b.max(p.z))
        });
    let h = hi - lo;
    let mut bands: std::collections::BTreeMap<i32, Vec<&Vec3>> = Default::default();
    for p in points
        .iter()
        .filter(|p| p.y.atan2(p.x).abs() > 60f32.to_radians() && p.z > lo + from * h && p.z < lo + to * h)
    {
        bands.entry((p.z / 0.004).floor() as i32).or_default().push(p);
    }
    let outer: Vec<&Vec3> = bands
        .values()
        .flat_map(|band| {
            let r_max = band.iter().map(|p| p.x.hypot(p.y)).fold(0.0, Real::max);
            band.iter()
                .copied()
                .filter(move |p| p.x.hypot(p.y) > r_max - 0.001)
        })
        .collect();
    if outer.len() < 16 {
        return None;
    }
    let xy: Vec<(f64, f64)> = outer.iter().map(|p| (p.x as f64, p.y as f64)).collect();
    let ((cx, cy), _, _) = crate::estimate::fit_circle(&xy)?;
    let z = outer.iter().map(|p| p.z).sum::<Real>() / outer.len() as Real;
    Some(Vec3::new(cx as Real, cy as Real, z))
}

/// Azimuth (about +z) of the handle, near +x after the estimate: the mean
/// direction of the vertices that stand out of the body by more than 3 mm,
/// the body's radius per 4 mm band being the largest radius of the vertices
/// on the far side (|azimuth| > 90°: the outer wall there). Outermost vertices alone would not do: a
/// flared rim can stand farther out than a low handle. 0 when none stand out.
fn handle_yaw(mesh: &TriMesh) -> Real {
    let band = |z: Real| (z / 0.004).floor() as i32;
    let mut far: HashMap<i32, Vec<Real>> = HashMap::new();
    for v in &mesh.vertices {
        if v.y.atan2(v.x).abs() > std::f32::consts::FRAC_PI_2 {
            far.entry(band(v.z)).or_default().push(v.x.hypot(v.y));
        }
    }
    let body: HashMap<i32, Real> = far
        .into_iter()
        .map(|(k, r)| (k, r.into_iter().fold(0.0, Real::max)))
        .collect();
    let mean: Vec3 = mesh
        .vertices
        .iter()
        .filter(|v| v.y.atan2(v.x).abs() < std::f32::consts::FRAC_PI_2)
        .filter(|v| body.get(&band(v.z)).is_some_and(|&r| v.x.hypot(v.y) > r + 0.003))
        .map(|v| Vec3::new(v.x, v.y, 0.0).normalize_or(Vec3::X))
        .sum();
    if mean.length() < 1e-6 {
        0.0
    } else {
        mean.y.atan2(mean.x)
    }
}

/// The boundary loops of a shell: vertex cycles along edges used once.
fn boundary_loops(mesh: &TriMesh) -> Vec<Vec<u32>> {
    let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
    for t in &mesh.triangles {
        for k in 0..3 {
            *directed.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
        }
    }
    let mut next: HashMap<u32, u32> = HashMap::new();
    for &(a, b) in directed.keys() {
        if !directed.contains_key(&(b, a)) {
            next.insert(a, b);
        }
    }
    let mut starts: Vec<u32> = next.keys().copied().collect();
    starts.sort_unstable();
    let mut seen = std::collections::HashSet::new();
    let mut loops = Vec::new();
    for s in starts {
        if seen.contains(&s) {
            continue;
        }
        let mut lp = vec![s];
        seen.insert(s);
        let mut v = s;
        while let Some(&n) = next.get(&v) {
            if n == s {
                break;
            }
            if !seen.insert(n) {
                // A figure-eight boundary: not a simple hole.
                lp.clear();
                break;
            }
            lp.push(n);
            v = n;
        }
        if lp.len() >= 3 {
            loops.push(lp);
        } else {
            loops.push(Vec::new());
        }
    }
    loops
}

/// Close a shell's single hole by a fan to its centroid. Returns what was
/// done, or `None` when the shell has another number of holes.
fn close_holes(mesh: &mut TriMesh, loops: &[Vec<u32>]) -> Option<String> {
    let [one] = loops else { return None };
    if one.is_empty() {
        return None;
    }
    // Boundary loops run along the mesh's boundary edges a → b; the patch
    // must use each as b → a, so it walks the loop reversed.
    let lp: Vec<u32> = one.iter().rev().copied().collect();
    let c = lp.iter().map(|&i| mesh.vertices[i as usize]).sum::<Vec3>() / lp.len() as Real;
    mesh.vertices.push(c);
    let ci = (mesh.vertices.len() - 1) as u32;
    for k in 0..lp.len() {
        mesh.triangles.push([ci, lp[k], lp[(k + 1) % lp.len()]]);
    }
    Some(format!("closed a hole of {} edges with a fan", lp.len()))
}

/// Bridge two nested, level boundary loops (a rim left open between the
/// outer and the inner wall) with a strip of triangles. `None` (and the mesh
/// untouched) when the two loops are not such a pair.
fn bridge_rim(mesh: &mut TriMesh, loops: &[Vec<u32>]) -> Option<String> {
    let [a, b] = loops else { return None };
    if a.is_empty() || b.is_empty() {
        return None;
    }
    let ring = |l: &Vec<u32>| -> (Vec3, Real) {
        let pts: Vec<Vec3> = l.iter().map(|&i| mesh.vertices[i as usize]).collect();
        let c = pts.iter().copied().sum::<Vec3>() / pts.len() as Real;
        let r = pts.iter().map(|p| p.distance(c)).sum::<Real>() / pts.len() as Real;
        (c, r)
    };
    let ((ca, ra), (cb, rb)) = (ring(a), ring(b));
    let (outer, inner, c, r_in, r_out) = if ra >= rb {
        (a, b, ca, rb, ra)
    } else {
        (b, a, cb, ra, rb)
    };
    // Nested and about level: the inner ring's centre lies well inside the
    // outer ring, and the gap between them is narrow.
    if ca.distance(cb) > 0.5 * r_in || r_out - r_in > 0.5 * r_out {
        return None;
    }
    // The patch walks the outer loop reversed (see `close_holes`); the inner
    // loop, as the patch's other boundary, runs the other way round, so it is
    // walked as the mesh has it: both then turn the same way about `normal`.
    let outer: Vec<u32> = outer.iter().rev().copied().collect();
    let normal = newell(
        &outer
            .iter()
            .map(|&i| mesh.vertices[i as usize])
            .collect::<Vec<_>>(),
    );
    let u = normal.any_orthonormal_vector();
    let v = normal.cross(u);
    let angle = |i: u32| {
        let d = mesh.vertices[i as usize] - c;
        d.dot(v).atan2(d.dot(u))
    };
    let start_in = (0..inner.len())
        .min_by(|&x, &y| {
            let o = mesh.vertices[outer[0] as usize];
            let dx = mesh.vertices[inner[x] as usize].distance(o);
            let dy = mesh.vertices[inner[y] as usize].distance(o);
            dx.total_cmp(&dy)
        })
        .expect("a loop has vertices");
    let inner: Vec<u32> = (0..inner.len())
        .map(|k| inner[(start_in + k) % inner.len()])
        .collect();
    // Angles from the outer loop's first vertex, unwrapped along each loop.
    let a0 = angle(outer[0]);
    let unwrap = |l: &[u32]| -> Vec<Real> {
        let mut out = Vec::with_capacity(l.len() + 1);
        let mut prev = 0.0;
        for k in 0..=l.len() {
            let mut d = angle(l[k % l.len()]) - a0;
            while d < prev - std::f32::consts::PI {
                d += std::f32::consts::TAU;
            }
            while d > prev + std::f32::consts::PI {
                d -= std::f32::consts::TAU;
            }
            out.push(d);
            prev = d;
        }
        out
    };
    let (ao, ai) = (unwrap(&outer), unwrap(&inner));
    let (no, ni) = (outer.len(), inner.len());
    let (mut i, mut j) = (0usize, 0usize);
    let mut strip = Vec::with_capacity(no + ni);
    while i < no || j < ni {
        if j >= ni || (i < no && ao[i + 1] <= ai[j + 1]) {
            strip.push([outer[i], outer[(i + 1) % no], inner[j % ni]]);
            i += 1;
        } else {
            strip.push([outer[i % no], inner[(j + 1) % ni], inner[j]]);
            j += 1;
        }
    }
    let before = mesh.triangles.len();
    mesh.triangles.extend(strip);
    // The strip must close the mesh (these were its only two holes); if it
    // does not, leave the mesh as it was for the per-shell repair to judge.
    if !mesh.closure().is_watertight() {
        mesh.triangles.truncate(before);
        return None;
    }
    Some(format!(
        "closed an open rim ({no} + {ni} edges) with a strip between the walls"
    ))
}

/// Newell's normal of a polygon.
fn newell(pts: &[Vec3]) -> Vec3 {
    let mut n = Vec3::ZERO;
    for k in 0..pts.len() {
        n += pts[k].cross(pts[(k + 1) % pts.len()]);
    }
    n.normalize_or(Vec3::Z)
}

/// VHACD per shell, with exact hulls of the triangles each part covers (voxel
/// hulls bulge by up to a voxel and close small openings). The hulls are
/// built here rather than by parry's `compute_exact_convex_hulls`, which
/// unwraps a failed hull (a flat sliver of a part) and panics; such a part
/// holds no volume and is dropped. Returns the [`Parts`]; a shell parry's decomposition itself panics on is an error (the
/// caller retries once on a finer grid). The panic is caught, not silenced:
/// a command line that wants a quiet terminal sets its own panic hook.
pub(crate) fn decompose(shells: &[TriMesh], resolution: u32) -> Result<Parts, String> {
    use crate::scene::solid::{ConvexPart, Solid};
    let params = parry3d::transformation::vhacd::VHACDParameters {
        resolution,
        concavity: 0.002,
        max_convex_hulls: 64,
        ..Default::default()
    };
    let mut out = Parts {
        points: Vec::new(),
        solid: Solid { parts: Vec::new() },
        dropped: 0,
    };
    for (i, s) in shells.iter().enumerate() {
        let points = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            parry3d::transformation::vhacd::VHACD::decompose(&params, &s.vertices, &s.triangles, true)
                .compute_primitive_intersections(&s.vertices, &s.triangles)
        }))
        .map_err(|_| format!("the convex decomposition of shell {} failed inside parry", i + 1))?;
        for pts in points {
            // Stored rounded to micrometres, so the rounded points must make a hull too.
            let hull = ConvexPart::from_points(&pts).and_then(|p| {
                let rounded: Vec<P3> = p.points().iter().map(|&v| to_p3(v)).collect();
                let part = ConvexPart::from_points(&rounded.iter().map(to_vec).collect::<Vec<_>>())?;
                Some((rounded, part))
            });
            match hull {
                Some((rounded, part)) => {
                    out.points.push(rounded);
                    out.solid.parts.push(part);
                }
                None => out.dropped += 1,
            }
        }
    }
    Ok(out)
}

/// A decomposition: each part's hull points as stored, the solid they make,
/// and how many flat slivers were dropped.
pub(crate) struct Parts {
    pub(crate) points: Vec<Vec<P3>>,
    pub(crate) solid: crate::scene::solid::Solid,
    pub(crate) dropped: usize,
}

/// The handle opening found in the slice.
#[derive(Debug, Clone)]
struct Opening {
    /// (x, z) of the free cell farthest from material.
    centre: (Real, Real),
    clearance: Real,
    /// The loop in the mug frame (y = 0).
    outline: Vec<Vec3>,
}

/// The y = 0 slice of the shells, rasterised over x ≥ 0.
struct Slice {
    nx: usize,
    nz: usize,
    x0: Real,
    z0: Real,
    material: Vec<bool>,
}

impl Slice {
    fn new(shells: &[TriMesh]) -> Slice {
        let (mut lo, mut hi) = (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY));
        for s in shells {
            let (a, b) = s.bounds();
            lo = lo.min(a);
            hi = hi.max(b);
        }
        let pad = 2.0 * SLICE_CELL;
        let (x0, z0) = (0.0, lo.z - pad);
        let nx = ((hi.x.max(0.0) + pad - x0) / SLICE_CELL).ceil() as usize + 1;
        let nz = ((hi.z + pad - z0) / SLICE_CELL).ceil() as usize + 1;
        let mut material = vec![false; nx * nz];
        for s in shells {
            // The shell's cut by y = 0, as segments in (x, z).
            let mut segs: Vec<((Real, Real), (Real, Real))> = Vec::new();
            for t in &s.triangles {
                let p = t.map(|i| s.vertices[i as usize]);
                let above = p.map(|v| v.y >= 0.0);
                let mut cut = Vec::with_capacity(2);
                for k in 0..3 {
                    let (a, b) = (p[k], p[(k + 1) % 3]);
                    if above[k] != above[(k + 1) % 3] {
                        let f = a.y / (a.y - b.y);
                        let q = a + (b - a) * f;
                        cut.push((q.x, q.z));
                    }
                }
                if cut.len() == 2 {
                    segs.push((cut[0], cut[1]));
                }
            }
            // Even–odd fill row by row.
            for j in 0..nz {
                let z = z0 + (j as Real + 0.5) * SLICE_CELL;
                let mut xs: Vec<Real> = segs
                    .iter()
                    .filter(|(a, b)| (a.1 > z) != (b.1 > z))
                    .map(|(a, b)| a.0 + (b.0 - a.0) * (z - a.1) / (b.1 - a.1))
                    .collect();
                xs.sort_by(|a, b| a.total_cmp(b));
                for w in xs.chunks_exact(2) {
                    let i0 = ((w[0] - x0) / SLICE_CELL - 0.5).ceil().max(0.0) as usize;
                    let i1 = ((w[1] - x0) / SLICE_CELL - 0.5).floor();
                    if i1 < 0.0 {
                        continue;
                    }
                    for i in i0..=(i1 as usize).min(nx - 1) {
                        material[j * nx + i] = true;
                    }
                }
            }
        }
        Slice {
            nx,
            nz,
            x0,
            z0,
            material,
        }
    }

    fn at(&self, i: usize, j: usize) -> (Real, Real) {
        (
            self.x0 + (i as Real + 0.5) * SLICE_CELL,
            self.z0 + (j as Real + 0.5) * SLICE_CELL,
        )
    }

    /// The largest free region not connected to the raster's border.
    fn enclosed_opening(&self) -> Option<Opening> {
        let (nx, nz) = (self.nx, self.nz);
        let mut label = vec![0u32; nx * nz];
        let mut next = 1u32;
        let mut best: Option<(usize, Vec<usize>)> = None;
        for start in 0..nx * nz {
            if self.material[start] || label[start] != 0 {
                continue;
            }
            let mut stack = vec![start];
            label[start] = next;
            let mut cells = Vec::new();
            let mut touches_border = false;
            while let Some(c) = stack.pop() {
                cells.push(c);
                let (i, j) = (c % nx, c / nx);
                if i == 0 || j == 0 || i + 1 == nx || j + 1 == nz {
                    touches_border = true;
                }
                for n in crate::geometry::grid_neighbours4(c, nx, nz) {
                    if !self.material[n] && label[n] == 0 {
                        label[n] = next;
                        stack.push(n);
                    }
                }
            }
            next += 1;
            if !touches_border && best.as_ref().is_none_or(|(n, _)| cells.len() > *n) {
                best = Some((cells.len(), cells));
            }
        }
        let (_, cells) = best?;
        // The cell farthest from material (brute force over the region's
        // boundary material cells: regions are a few thousand cells).
        let boundary: Vec<(Real, Real)> = cells
            .iter()
            .flat_map(|&c| {
                let (i, j) = (c % nx, c / nx);
                [
                    (i.wrapping_sub(1), j),
                    (i + 1, j),
                    (i, j.wrapping_sub(1)),
                    (i, j + 1),
                ]
            })
            .filter(|&(i, j)| i < nx && j < nz && self.material[j * nx + i])
            .map(|(i, j)| self.at(i, j))
            .collect();
        let dist = |p: (Real, Real)| {
            boundary
                .iter()
                .map(|q| ((p.0 - q.0).powi(2) + (p.1 - q.1).powi(2)).sqrt())
                .fold(Real::INFINITY, Real::min)
        };
        let (centre, clearance) = cells
            .iter()
            .step_by(3)
            .map(|&c| {
                let p = self.at(c % nx, c / nx);
                (p, dist(p))
            })
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        // Half a cell: the boundary cells' centres stand that far inside material.
        let clearance = (clearance - 0.5 * SLICE_CELL).max(0.0);
        // The outline, star-shaped about the centre, grown 1 mm into the tube.
        let material_at = |x: Real, z: Real| {
            let i = ((x - self.x0) / SLICE_CELL).floor();
            let j = ((z - self.z0) / SLICE_CELL).floor();
            if i < 0.0 || j < 0.0 || i as usize >= nx || j as usize >= nz {
                return true;
            }
            self.material[j as usize * nx + i as usize]
        };
        let outline = (0..72)
            .map(|k| {
                let a = k as Real * std::f32::consts::TAU / 72.0;
                let (dx, dz) = (a.cos(), a.sin());
                let mut d = 0.0;
                while !material_at(centre.0 + dx * d, centre.1 + dz * d) && d < 0.5 {
                    d += 0.5 * SLICE_CELL;
                }
                d += 0.001;
                Vec3::new(centre.0 + dx * d, 0.0, centre.1 + dz * d)
            })
            .collect();
        Some(Opening {
            centre,
            clearance,
            outline,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::library::generate_mug;

    #[test]
    fn a_procedural_mug_imports_to_its_own_frame() {
        let original = generate_mug(2024, MugSplit::Unseen, 0).unwrap();
        let imported = import_mesh(
            original.mesh.clone(),
            Path::new("mug.obj"),
            &ImportOptions::new("again"),
        )
        .unwrap();
        let t = imported.file_to_mug;
        let angle = t.rotation.angle_between(Rot::IDENTITY).to_degrees();
        eprintln!("frame off by {angle}°, origin by {:?}", t.translation);
        assert!(angle < 1.0, "frame off by {angle}°: {:?}", imported.report);
        assert!(
            t.translation.length() < 0.001,
            "origin off by {:?}",
            t.translation
        );
    }
}
