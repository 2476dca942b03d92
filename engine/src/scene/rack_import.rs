//! A user's own rack (issue #18, `lhgd rack import`): a mesh (OBJ or STL) and a
//! small JSON naming its hooks, made into a `User`-split rack asset that a
//! rack-general model serves without retraining.
//!
//! Hooks are *given*, not found: the JSON lists each hook's centreline (from
//! where it leaves the post or board to its tip, in the mesh file's own units
//! and axes), optionally its section and names. Finding hooks automatically
//! would mean telling a peg from a post, a bracket or a decorative curl,
//! which no heuristic does reliably; a wrong guess would put mugs on a
//! bracket. A missing section is estimated as a round rod whose radius is the
//! centreline's median distance to the surface (a rod's axis lies its radius
//! from the surface), and every given point is checked to lie on the mesh's
//! material.
//!
//! Checks, each with its own error naming the file and the fix: the mesh
//! reads, every shell is closed and consistently oriented, the size is a rack
//! (5 cm – 2 m, units given or chosen), the up axis (y or z; default z),
//! at least one hook, each centreline on the mesh. The rack frame is the
//! standard one: +z up, origin at the centre of the footprint (the bounding
//! box of the lowest 5 mm), so a rack set on a table sits at z = 0.

use std::path::{Path, PathBuf};

use parry3d::query::PointQuery;
use serde::{Deserialize, Serialize};

use crate::geometry::{Real, Rot, Vec3};
use crate::scene::SceneError;
use crate::scene::asset::{ASSET_FORMAT, HookMeta, Rack, RackMeta, round_mesh, to_p3};
use crate::scene::import::{Units, decompose, read_mesh};
use crate::scene::mesh::TriMesh;
use crate::scene::rack::Section;
use crate::scene::rack_family::RackSplit;

/// A rack is 5 cm – 2 m across its largest extent.
const RACK_EXTENT: (Real, Real) = (0.05, 2.0);
/// A centreline point may lie this far beyond a rod's radius from the
/// surface (a slightly coarse centreline, a faceted rod).
const ON_MESH_SLACK: Real = 0.003;
/// Thinnest and thickest rod an estimated section may have (m).
const ROD_RADIUS: (Real, Real) = (0.0015, 0.02);
/// Height of the footprint slab whose bounding box centres the frame (m).
const FOOTPRINT_SLAB: Real = 0.005;
/// Root-to-tip elevation a hook may have (degrees): beyond, the up axis is wrong.
const HOOK_ELEVATION: (Real, Real) = (-30.0, 75.0);
/// VHACD resolution of the rack's collision parts.
const VHACD_RESOLUTION: u32 = 96;

/// Which file axis points up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RackUp {
    Y,
    #[default]
    Z,
}

/// One hook of the JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HookSpec {
    /// From where the hook leaves its support to its tip, ≥ 2 points, file units.
    pub centreline: Vec<[Real; 3]>,
    /// The rod's section in file units; estimated (round) when absent.
    #[serde(default)]
    pub section: Option<Section>,
    /// Names an instruction may use ("blue", "mine").
    #[serde(default)]
    pub names: Vec<String>,
}

/// The JSON beside a rack mesh (`lhgd rack import --hooks`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RackSpec {
    pub hooks: Vec<HookSpec>,
    /// Horizontal direction (file axes) from the rack toward a person at its
    /// front: what "left" and "right" of an instruction are seen from.
    /// Default: −y of the rack frame.
    #[serde(default)]
    pub front: Option<[Real; 3]>,
}

/// Why a rack could not be imported.
#[derive(Debug, thiserror::Error)]
pub enum RackImportError {
    #[error(transparent)]
    Mesh(#[from] crate::scene::import::ImportError),
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("{path}: cannot read the hooks file: {message}")]
    Spec { path: PathBuf, message: String },
    #[error("{path}: {problem}")]
    BadSpec { path: PathBuf, problem: String },
    #[error(
        "{path}: the mesh's largest extent is {extent} file units; no unit makes that a rack (5 cm – 2 m){hint}"
    )]
    AbsurdSize {
        path: PathBuf,
        extent: Real,
        hint: String,
    },
    #[error(
        "{path}: shell {shell} of {shells} is not closed ({open_edges} open edges, {non_manifold} non-manifold); close it in your modeller (e.g. Blender: Mesh ▸ Clean Up ▸ Fill Holes, then Normals ▸ Recalculate Outside)"
    )]
    Open {
        path: PathBuf,
        shell: usize,
        shells: usize,
        open_edges: usize,
        non_manifold: usize,
    },
    #[error(
        "{spec}: hook {hook}'s centreline point {point} ({at}) is {off_mm:.1} mm from the mesh's surface, more than its rod radius {radius_mm:.1} mm + {slack_mm:.0} mm: it is not on the rack (check the hooks file's units and axes: they are the mesh file's)"
    )]
    OffMesh {
        spec: PathBuf,
        hook: usize,
        point: usize,
        at: String,
        off_mm: Real,
        radius_mm: Real,
        slack_mm: Real,
    },
    #[error(
        "{path}: with --up {up}, hook {hook} runs {degrees:.0}° from the horizontal (root to tip): hooks leave their support level or climbing, so the mesh's up axis is another one; try the other --up"
    )]
    UpAxis {
        path: PathBuf,
        hook: usize,
        degrees: Real,
        up: &'static str,
    },
    #[error(
        "{spec}: hook {hook}: the estimated rod radius {radius_mm:.1} mm is outside 1.5–20 mm: check that the hooks file's units and axes are the mesh file's, or give the hook's `section`"
    )]
    Radius {
        spec: PathBuf,
        hook: usize,
        radius_mm: Real,
    },
    #[error("{path}: {why}; simplify or remesh the rack and try again")]
    Decomposition { path: PathBuf, why: String },
}

/// `rack` as a y-up modeller working in millimetres would store it: the mesh
/// and the hooks file (no sections, names or front), which [`import_rack`]
/// with [`RackUp::Y`] brings back to the rack's own frame. `lhgd rack
/// example` writes one; the tests import such files.
pub fn as_modeller_file(rack: &Rack) -> (TriMesh, RackSpec) {
    // Rack frame → file: z up → y up, (x, y, z) ↦ (x, z, −y); metres → mm.
    let to_file = |v: Vec3| Vec3::new(v.x, v.z, -v.y) * 1000.0;
    let mesh = TriMesh {
        vertices: rack.mesh.vertices.iter().map(|&v| to_file(v)).collect(),
        triangles: rack.mesh.triangles.clone(),
    };
    let spec = RackSpec {
        hooks: rack
            .hooks
            .iter()
            .map(|h| HookSpec {
                centreline: h.centreline.iter().map(|&p| to_file(p).to_array()).collect(),
                section: None,
                names: Vec::new(),
            })
            .collect(),
        front: None,
    };
    (mesh, spec)
}

/// Read the hooks file.
pub fn read_spec(path: &Path) -> Result<RackSpec, RackImportError> {
    let text = std::fs::read_to_string(path).map_err(|e| RackImportError::Spec {
        path: path.into(),
        message: e.to_string(),
    })?;
    serde_json::from_str(&text).map_err(|e| RackImportError::Spec {
        path: path.into(),
        message: e.to_string(),
    })
}

/// What an import made, and the lines of its report.
#[derive(Debug, Clone)]
pub struct ImportedRack {
    pub rack: Rack,
    pub scale: Real,
    pub report: Vec<String>,
}

/// Import the rack mesh at `mesh_path` with the hooks of `spec` (read from
/// `spec_path`, which names it in messages).
pub fn import_rack(
    mesh_path: &Path,
    spec: &RackSpec,
    spec_path: &Path,
    id: &str,
    units: Units,
    up: RackUp,
) -> Result<ImportedRack, RackImportError> {
    let raw = read_mesh(mesh_path)?;
    let mut report = Vec::new();
    let bad = |problem: String| RackImportError::BadSpec {
        path: spec_path.into(),
        problem,
    };
    if spec.hooks.is_empty() {
        return Err(bad("no hooks: list at least one hook's centreline".into()));
    }
    for (i, h) in spec.hooks.iter().enumerate() {
        if h.centreline.len() < 2 {
            return Err(bad(format!(
                "hook {i}: a centreline needs at least 2 points (root, tip)"
            )));
        }
        if h.centreline.iter().flatten().any(|v| !v.is_finite()) {
            return Err(bad(format!(
                "hook {i}: a centreline coordinate is not a finite number"
            )));
        }
        if h.centreline.windows(2).any(|w| w[0] == w[1]) {
            return Err(bad(format!(
                "hook {i}: two consecutive centreline points coincide"
            )));
        }
        if let Some(n) = h
            .names
            .iter()
            .find(|n| n.is_empty() || n.contains(char::is_whitespace))
        {
            return Err(bad(format!(
                "hook {i}: name {n:?}: a name is one word (instructions name a hook by one word)"
            )));
        }
    }
    // Units.
    let (lo, hi) = raw.bounds();
    let extent = (hi - lo).max_element();
    let in_range = |e: Real| (RACK_EXTENT.0..=RACK_EXTENT.1).contains(&e);
    let scale = match units.scale() {
        Some(s) if in_range(extent * s) => s,
        Some(s) => {
            return Err(RackImportError::AbsurdSize {
                path: mesh_path.into(),
                extent,
                hint: format!(" (with --units {} it is {:.2} m)", units.name(), extent * s),
            });
        }
        None => {
            let Some(&(s, name)) = [(1.0, "m"), (0.01, "cm"), (0.001, "mm")]
                .iter()
                .find(|(s, _)| in_range(extent * s))
            else {
                return Err(RackImportError::AbsurdSize {
                    path: mesh_path.into(),
                    extent,
                    hint: String::new(),
                });
            };
            report.push(format!("units: {name} (largest extent {:.2} m)", extent * s));
            s
        }
    };
    // Up axis, then the rack frame: footprint centre at the origin, bottom at z = 0.
    let turn = match up {
        RackUp::Z => Rot::IDENTITY,
        // File +y up → +z up.
        RackUp::Y => Rot::from_rotation_x(std::f32::consts::FRAC_PI_2),
    };
    let oriented: Vec<Vec3> = raw.vertices.iter().map(|&v| turn * (v * scale)).collect();
    let z0 = oriented.iter().map(|v| v.z).fold(Real::INFINITY, Real::min);
    let (flo, fhi) = oriented.iter().filter(|v| v.z <= z0 + FOOTPRINT_SLAB).fold(
        (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY)),
        |(a, b), &v| (a.min(v), b.max(v)),
    );
    let origin = Vec3::new(0.5 * (flo.x + fhi.x), 0.5 * (flo.y + fhi.y), z0);
    let to_rack = |v: Vec3| turn * (v * scale) - origin;
    let mesh = round_mesh(&TriMesh {
        vertices: raw.vertices.iter().map(|&v| to_rack(v)).collect(),
        triangles: raw.triangles.clone(),
    });
    // Closed shells.
    let shells = mesh.shells();
    for (i, s) in shells.iter().enumerate() {
        let c = s.closure();
        if !c.is_watertight() {
            return Err(RackImportError::Open {
                path: mesh_path.into(),
                shell: i + 1,
                shells: shells.len(),
                open_edges: c.open_edges,
                non_manifold: c.non_manifold_edges,
            });
        }
    }
    // Hooks: on the material, sections given or estimated.
    let surface =
        parry3d::shape::TriMesh::new(mesh.vertices.clone(), mesh.triangles.clone()).map_err(|e| {
            RackImportError::Decomposition {
                path: mesh_path.into(),
                why: format!("the mesh cannot be indexed ({e:?})"),
            }
        })?;
    let mut hooks = Vec::with_capacity(spec.hooks.len());
    for (i, h) in spec.hooks.iter().enumerate() {
        let centreline: Vec<Vec3> = h.centreline.iter().map(|&p| to_rack(Vec3::from(p))).collect();
        let off: Vec<Real> = centreline
            .iter()
            .map(|&p| surface.distance_to_local_point(p, false))
            .collect();
        let section = match h.section {
            Some(Section::Round { radius }) => Section::Round {
                radius: radius * scale,
            },
            Some(Section::Rect { width, thickness }) => Section::Rect {
                width: width * scale,
                thickness: thickness * scale,
            },
            None => {
                let mut d = off.clone();
                d.sort_by(Real::total_cmp);
                let radius = d[d.len() / 2];
                if !(ROD_RADIUS.0..=ROD_RADIUS.1).contains(&radius) {
                    return Err(RackImportError::Radius {
                        spec: spec_path.into(),
                        hook: i,
                        radius_mm: radius * 1e3,
                    });
                }
                report.push(format!(
                    "hook {i}: round rod, radius {:.1} mm (estimated)",
                    radius * 1e3
                ));
                Section::Round { radius }
            }
        };
        // A hook leaves its support level or climbing (the family's steepest
        // rise is 35°, a J tip turns up at its end); one that points straight
        // up or down is what a wrong up axis makes of a level hook.
        let rise = centreline[centreline.len() - 1] - centreline[0];
        let elevation = (rise.z / rise.length()).clamp(-1.0, 1.0).asin().to_degrees();
        if !(HOOK_ELEVATION.0..=HOOK_ELEVATION.1).contains(&elevation) {
            return Err(RackImportError::UpAxis {
                path: mesh_path.into(),
                hook: i,
                degrees: elevation,
                up: match up {
                    RackUp::Y => "y",
                    RackUp::Z => "z",
                },
            });
        }
        let limit = section.bounding_radius() + ON_MESH_SLACK;
        if let Some((j, &d)) = off.iter().enumerate().find(|&(_, &d)| d > limit) {
            let p = centreline[j];
            return Err(RackImportError::OffMesh {
                spec: spec_path.into(),
                hook: i,
                point: j,
                at: format!("{:.3}, {:.3}, {:.3} m in the rack frame", p.x, p.y, p.z),
                off_mm: d * 1e3,
                radius_mm: section.bounding_radius() * 1e3,
                slack_mm: ON_MESH_SLACK * 1e3,
            });
        }
        hooks.push(HookMeta {
            label: format!("hook_{i}"),
            names: h.names.clone(),
            centreline: centreline.iter().map(|&p| to_p3(p)).collect(),
            section,
        });
    }
    let parts = decompose(&shells, VHACD_RESOLUTION).map_err(|why| RackImportError::Decomposition {
        path: mesh_path.into(),
        why,
    })?;
    if parts.dropped > 0 {
        report.push(format!(
            "{} flat sliver(s) of the decomposition dropped",
            parts.dropped
        ));
    }
    report.push(format!("{} convex parts", parts.points.len()));
    let front = spec.front.map(|f| {
        let f = turn * Vec3::from(f);
        to_p3(Vec3::new(f.x, f.y, 0.0).normalize_or(Vec3::NEG_Y))
    });
    let meta = RackMeta {
        format: ASSET_FORMAT,
        id: id.into(),
        mesh: format!("{id}.obj"),
        params: None,
        front,
        split: RackSplit::User,
        hooks,
        parts: parts.points,
    };
    let rack = Rack::from_meta(meta, mesh, mesh_path)?;
    Ok(ImportedRack { rack, scale, report })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::language::RackFacts;
    use crate::scene::rack::standard_racks;

    /// The error of an import that must fail (an accepted rack is not printed: it is huge).
    trait Refused {
        fn refused(self) -> RackImportError;
    }

    impl<T> Refused for Result<T, RackImportError> {
        fn refused(self) -> RackImportError {
            match self {
                Ok(_) => panic!("the import accepted it"),
                Err(e) => e,
            }
        }
    }

    /// `rack`'s mesh written in millimetres with y up, and the hooks file a
    /// user would write for it (centrelines in the same units and axes).
    fn as_a_user_would(rack: &Rack, dir: &Path) -> (PathBuf, RackSpec) {
        let (mesh, spec) = as_modeller_file(rack);
        let path = dir.join("mine.obj");
        std::fs::write(&path, mesh.to_obj("a user's rack")).unwrap();
        (path, spec)
    }

    #[test]
    fn a_rack_written_in_mm_with_y_up_comes_back_to_its_own_frame() {
        let dir = tempfile::tempdir().unwrap();
        let original = Rack::generate(&standard_racks()[4]).unwrap(); // rack_curve
        let (mesh, mut spec) = as_a_user_would(&original, dir.path());
        spec.hooks[1].names = vec!["blue".into()];
        let spec_path = dir.path().join("mine.json");
        let got = import_rack(&mesh, &spec, &spec_path, "mine", Units::Auto, RackUp::Y).unwrap();
        assert_eq!(got.scale, 0.001);
        let rack = got.rack;
        assert_eq!(rack.meta.split, RackSplit::User);
        for (a, b) in rack.hooks.iter().zip(&original.hooks) {
            for (p, q) in a.centreline.iter().zip(&b.centreline) {
                assert!(p.distance(*q) < 2e-6, "{p} vs {q}");
            }
            // The estimated radius of a 16-gon rod of radius 5 mm.
            let Section::Round { radius } = a.section else {
                panic!()
            };
            assert!((radius - 0.005).abs() < 0.0005, "radius {radius}");
        }
        // Grounding sees the same hooks (and the owner's name).
        let (f, g) = (RackFacts::of(&rack), RackFacts::of(&original));
        for (a, b) in f.hooks.iter().zip(&g.hooks) {
            assert!((a.height - b.height).abs() < 1e-5 && (a.turn_deg - b.turn_deg).abs() < 0.1);
        }
        assert_eq!(f.hooks[1].names, ["blue"]);
        // The collision parts cover the rack: a point on each rod's axis is inside them.
        for h in &rack.hooks {
            let (p, _) = h.point_at(0.5);
            assert!(
                rack.solid.parts.iter().any(|part| part.contains(p, 0.0)),
                "rod axis point {p} outside every part"
            );
        }
    }

    #[test]
    fn every_user_mistake_gets_its_own_error() {
        let dir = tempfile::tempdir().unwrap();
        let original = Rack::generate(&standard_racks()[1]).unwrap();
        let (mesh, spec) = as_a_user_would(&original, dir.path());
        let sp = dir.path().join("mine.json");
        let import = |spec: &RackSpec, units, up| import_rack(&mesh, spec, &sp, "mine", units, up);
        // A hooks file in metres beside a mesh in millimetres: its points are not on the mesh.
        let mut metres = spec.clone();
        for h in &mut metres.hooks {
            for p in &mut h.centreline {
                *p = p.map(|v| v / 1000.0);
            }
        }
        let err = import(&metres, Units::Auto, RackUp::Y).refused();
        assert!(matches!(err, RackImportError::Radius { .. }), "{err}");
        // With its section given, the same points are found off the rods.
        for h in &mut metres.hooks {
            h.section = Some(Section::Round { radius: 5.0 });
            for p in &mut h.centreline {
                p[1] += 200.0;
            }
        }
        let err = import(&metres, Units::Auto, RackUp::Y).refused();
        assert!(matches!(err, RackImportError::OffMesh { .. }), "{err}");
        assert!(err.to_string().contains("units and axes"), "{err}");
        // Wrong units given.
        let err = import(&spec, Units::Metres, RackUp::Y).refused();
        assert!(matches!(err, RackImportError::AbsurdSize { .. }), "{err}");
        // No hooks; a one-point centreline; a two-word name.
        let none = RackSpec {
            hooks: vec![],
            front: None,
        };
        assert!(matches!(
            import(&none, Units::Auto, RackUp::Y),
            Err(RackImportError::BadSpec { .. })
        ));
        let mut short = spec.clone();
        short.hooks[0].centreline.truncate(1);
        assert!(
            import(&short, Units::Auto, RackUp::Y)
                .refused()
                .to_string()
                .contains("2 points")
        );
        let mut named = spec.clone();
        named.hooks[0].names = vec!["the blue".into()];
        assert!(
            import(&named, Units::Auto, RackUp::Y)
                .refused()
                .to_string()
                .contains("one word")
        );
        // An open mesh.
        let mut open = TriMesh::load_obj(&mesh).unwrap();
        open.triangles.pop();
        let open_path = dir.path().join("open.obj");
        std::fs::write(&open_path, open.to_obj("open")).unwrap();
        let err = import_rack(&open_path, &spec, &sp, "mine", Units::Auto, RackUp::Y).refused();
        assert!(
            matches!(err, RackImportError::Open { .. }) && err.to_string().contains("Fill Holes"),
            "{err}"
        );
        // The wrong up axis, on a rack whose hooks leave toward ±y (they then point up and down).
        let turned = {
            let mut r = original.clone();
            let q = Rot::from_rotation_z(std::f32::consts::FRAC_PI_2);
            r.mesh.vertices.iter_mut().for_each(|v| *v = q * *v);
            r.hooks
                .iter_mut()
                .for_each(|h| h.centreline.iter_mut().for_each(|p| *p = q * *p));
            r
        };
        let sub = dir.path().join("turned");
        std::fs::create_dir_all(&sub).unwrap();
        let (turned_mesh, turned_spec) = as_a_user_would(&turned, &sub);
        let err = import_rack(&turned_mesh, &turned_spec, &sp, "mine", Units::Auto, RackUp::Z).refused();
        assert!(
            matches!(err, RackImportError::UpAxis { .. }) && err.to_string().contains("--up"),
            "{err}"
        );
        assert!(import_rack(&turned_mesh, &turned_spec, &sp, "mine", Units::Auto, RackUp::Y).is_ok());
        // A hooks file that is not JSON.
        std::fs::write(&sp, "{ hooks: ").unwrap();
        assert!(matches!(read_spec(&sp), Err(RackImportError::Spec { .. })));
    }
}
