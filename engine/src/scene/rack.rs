//! Procedural racks (DESIGN §7): a mount (a base plate and a post, a mug-tree
//! disc and a post, or a wall board) and hooks leaving it. The paper's five
//! racks ([`standard_racks`]) are a plate, a post and two hooks whose
//! difference is what the instruction names; the broad family of
//! [`crate::scene::rack_family`] varies everything.
//!
//! Rack frame: origin at the centre of the base footprint, +z up. The paper's
//! two hooks leave the post in opposite directions (+x and −x) so a mug
//! hanging on one never touches the other.

use serde::{Deserialize, Serialize};

use crate::geometry::{Real, Vec3};
use crate::scene::mesh::{TriMesh, box_mesh, circle_profile, rect_profile, revolve, sweep};

/// Segments around round cross-sections (post, round rods).
const ROUND_SEGMENTS: usize = 16;
/// Centreline points of a straight hook; a curved one gets more.
const STRAIGHT_POINTS: usize = 6;
const CURVED_POINTS: usize = 13;

/// Cross-section of a hook rod.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Section {
    Round {
        radius: Real,
    },
    /// `width` is horizontal, `thickness` vertical (before tilt).
    Rect {
        width: Real,
        thickness: Real,
    },
}

/// As the tables print it: `round r=5.0mm`, `rect 12x8mm`.
impl std::fmt::Display for Section {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Section::Round { radius } => write!(f, "round r={:.1}mm", radius * 1e3),
            Section::Rect { width, thickness } => {
                write!(f, "rect {:.0}x{:.0}mm", width * 1e3, thickness * 1e3)
            }
        }
    }
}

impl Section {
    /// Radius of the circle that bounds the section.
    pub fn bounding_radius(&self) -> Real {
        match *self {
            Section::Round { radius } => radius,
            Section::Rect { width, thickness } => 0.5 * (width * width + thickness * thickness).sqrt(),
        }
    }
}

fn is_zero(v: &Real) -> bool {
    *v == 0.0
}

/// What the hooks leave from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mount {
    /// A box base plate (`base_half`) and a round post (the paper's racks).
    #[default]
    Plate,
    /// A mug tree: a round disc base of radius `base_half[0]`, thickness
    /// `2 · base_half[2]`, and a round post.
    Disc,
    /// A wall board: a vertical box of half-thickness `post_radius` (along x),
    /// half-width `base_half[1]` (along y) and height `post_height`; hooks
    /// leave its front face (+x) at their `lateral` offsets. No base.
    Wall,
}

impl Mount {
    fn is_plate(&self) -> bool {
        *self == Mount::Plate
    }
}

/// Parameters of one hook.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HookParams {
    /// The word of the instruction that names this hook ("higher", "tilted", …).
    pub label: String,
    /// Height of the hook's root on the post (m).
    pub height: Real,
    /// Direction the hook leaves the post, about +z (degrees; 0 = +x).
    pub azimuth_deg: Real,
    /// Upward tilt of the rod's root segment (degrees).
    pub tilt_deg: Real,
    /// Total upward bend along the rod (degrees; 0 = straight).
    pub bend_deg: Real,
    /// Rod length from the post surface to the tip, along the centreline (m).
    pub length: Real,
    pub section: Section,
    /// Extra upward bend over the last [`TIP_FRACTION`] of the rod (degrees;
    /// a J-shaped tip). 0 for the paper's racks.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub tip_deg: Real,
    /// Horizontal offset of the root perpendicular to the hook's direction
    /// (m; where along a wall board it leaves). 0 on a post.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub lateral: Real,
}

/// The share of the rod's length that a J tip's extra bend spans.
pub const TIP_FRACTION: Real = 0.25;

/// Parameters of a rack.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RackParams {
    pub id: String,
    /// Half-extents of the base plate (x, y, z).
    pub base_half: [Real; 3],
    pub post_radius: Real,
    pub post_height: Real,
    pub hooks: Vec<HookParams>,
    /// The paper's racks stand on a plate; the family also has discs and walls.
    #[serde(default, skip_serializing_if = "Mount::is_plate")]
    pub mount: Mount,
}

/// Generated geometry of a rack.
#[derive(Debug, Clone)]
pub struct RackGeometry {
    pub mesh: TriMesh,
    pub part_points: Vec<Vec<Vec3>>,
    /// Per hook: the centreline from the post surface to the tip (rack frame).
    pub centrelines: Vec<Vec<Vec3>>,
}

const ROD: Section = Section::Round { radius: 0.005 };

fn hook(label: &str, height: Real, azimuth_deg: Real) -> HookParams {
    HookParams {
        label: label.into(),
        height,
        azimuth_deg,
        tilt_deg: 0.0,
        bend_deg: 0.0,
        length: 0.13,
        section: ROD,
        tip_deg: 0.0,
        lateral: 0.0,
    }
}

/// The five racks of the paper's experiments, each differing in one attribute.
pub fn standard_racks() -> Vec<RackParams> {
    let rack = |id: &str, a: HookParams, b: HookParams| RackParams {
        id: id.into(),
        base_half: [0.11, 0.11, 0.008],
        post_radius: 0.012,
        post_height: 0.42,
        hooks: vec![a, b],
        mount: Mount::Plate,
    };
    vec![
        rack(
            "rack_length",
            HookParams {
                length: 0.17,
                ..hook("longer", 0.30, 0.0)
            },
            HookParams {
                length: 0.10,
                ..hook("shorter", 0.30, 180.0)
            },
        ),
        rack(
            "rack_height",
            hook("higher", 0.36, 0.0),
            hook("lower", 0.24, 180.0),
        ),
        rack(
            "rack_tilt",
            hook("horizontal", 0.30, 0.0),
            HookParams {
                tilt_deg: 30.0,
                ..hook("tilted", 0.28, 180.0)
            },
        ),
        rack(
            "rack_section",
            HookParams {
                section: Section::Rect {
                    width: 0.012,
                    thickness: 0.008,
                },
                ..hook("rectangular", 0.30, 0.0)
            },
            hook("cylindrical", 0.30, 180.0),
        ),
        rack(
            "rack_curve",
            HookParams {
                bend_deg: 55.0,
                length: 0.14,
                ..hook("curved", 0.30, 0.0)
            },
            hook("straight", 0.30, 180.0),
        ),
    ]
}

impl HookParams {
    /// Unit horizontal direction the hook leaves the post.
    pub fn direction(&self) -> Vec3 {
        let a = self.azimuth_deg.to_radians();
        Vec3::new(a.cos(), a.sin(), 0.0)
    }

    /// Centreline from the post surface (or from inside the post, `from_axis`) to the tip.
    /// The rod climbs at `tilt_deg` and bends upward uniformly by `bend_deg`.
    fn centreline_from(&self, post_radius: Real, from_axis: bool) -> Vec<Vec3> {
        let d = self.direction();
        let n = if self.bend_deg.abs() > 0.0 || self.tip_deg.abs() > 0.0 {
            CURVED_POINTS
        } else {
            STRAIGHT_POINTS
        };
        let axis_point = Vec3::new(0.0, 0.0, self.height) + Vec3::Z.cross(d) * self.lateral;
        let root = axis_point + d * post_radius;
        let step = self.length / (n - 1) as Real;
        let mut pts = Vec::with_capacity(n + 1);
        if from_axis {
            // Halfway into the post: anchored in it, and never on the axis where the
            // caps of two hooks at one height would share a vertex.
            pts.push(axis_point + d * (0.5 * post_radius));
        }
        let mut p = root;
        pts.push(p);
        let tilt = self.tilt_deg.to_radians();
        let bend = self.bend_deg.to_radians();
        let tip = self.tip_deg.to_radians();
        for i in 1..n {
            // Elevation of segment i: tilt plus the bend accumulated so far (midpoint
            // rule), plus the J tip's bend over the last TIP_FRACTION of the rod.
            let u = (i as Real - 0.5) / (n - 1) as Real;
            let tip_part = ((u - (1.0 - TIP_FRACTION)) / TIP_FRACTION).clamp(0.0, 1.0);
            let elev = tilt + bend * u + tip * tip_part;
            p += (d * elev.cos() + Vec3::Z * elev.sin()) * step;
            pts.push(p);
        }
        pts
    }

    /// The labelled centreline: post surface → tip (what the success test uses).
    pub fn centreline(&self, post_radius: Real) -> Vec<Vec3> {
        self.centreline_from(post_radius, false)
    }
}

impl RackParams {
    /// The mount's shells and convex parts.
    fn mount_parts(&self) -> (TriMesh, Vec<Vec<Vec3>>) {
        let [bx, by, bz] = self.base_half;
        let round = |r: Real, z0: Real, z1: Real| {
            let (m, rings) = revolve(&[(0.0, z0), (r, z0), (r, z1), (0.0, z1)], ROUND_SEGMENTS);
            let pts = rings[1]
                .iter()
                .chain(rings[2].iter())
                .map(|&i| m.vertices[i as usize])
                .collect::<Vec<_>>();
            (m, pts)
        };
        let (mut mesh, mut part_points) = match self.mount {
            Mount::Plate => {
                let base = box_mesh(Vec3::new(0.0, 0.0, bz), Vec3::new(bx, by, bz));
                (base.clone(), vec![base.vertices])
            }
            Mount::Disc => {
                let (m, pts) = round(bx, 0.0, 2.0 * bz);
                (m, vec![pts])
            }
            Mount::Wall => {
                let h = 0.5 * self.post_height;
                let board = box_mesh(Vec3::new(0.0, 0.0, h), Vec3::new(self.post_radius, by, h));
                return (board.clone(), vec![board.vertices]);
            }
        };
        let (post, pts) = round(self.post_radius, 0.0, self.post_height);
        part_points.push(pts);
        mesh.append(&post);
        (mesh, part_points)
    }

    pub fn build(&self) -> RackGeometry {
        let (mut mesh, mut part_points) = self.mount_parts();
        let mut centrelines = Vec::new();
        for h in &self.hooks {
            // The solid rod starts on the post axis so it is anchored in the post.
            let path = h.centreline_from(self.post_radius, true);
            let profile = match h.section {
                Section::Round { radius } => circle_profile(radius, ROUND_SEGMENTS),
                Section::Rect { width, thickness } => rect_profile(0.5 * thickness, 0.5 * width),
            };
            // Frame normal = up (tilted with the rod), so a rectangular section keeps
            // its width horizontal.
            let (tube, tube_rings) = sweep(&path, &profile, Vec3::Z);
            mesh.append(&tube);
            for w in tube_rings.windows(2) {
                part_points.push(w[0].iter().chain(w[1].iter()).copied().collect());
            }
            centrelines.push(h.centreline(self.post_radius));
        }
        RackGeometry {
            mesh,
            part_points,
            centrelines,
        }
    }
}
