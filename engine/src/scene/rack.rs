//! The five procedural racks (DESIGN §7): a base, a post and two hooks whose
//! difference is what the instruction names.
//!
//! Rack frame: origin at the centre of the base footprint, +z up. The two
//! hooks leave the post in opposite directions (+x and −x) so a mug hanging on
//! one never touches the other.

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

impl Section {
    /// Radius of the circle that bounds the section.
    pub fn bounding_radius(&self) -> Real {
        match *self {
            Section::Round { radius } => radius,
            Section::Rect { width, thickness } => 0.5 * (width * width + thickness * thickness).sqrt(),
        }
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
}

/// Parameters of a rack.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RackParams {
    pub id: String,
    /// Half-extents of the base plate (x, y, z).
    pub base_half: [Real; 3],
    pub post_radius: Real,
    pub post_height: Real,
    pub hooks: Vec<HookParams>,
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
        let n = if self.bend_deg.abs() > 0.0 {
            CURVED_POINTS
        } else {
            STRAIGHT_POINTS
        };
        let root = Vec3::new(0.0, 0.0, self.height) + d * post_radius;
        let step = self.length / (n - 1) as Real;
        let mut pts = Vec::with_capacity(n + 1);
        if from_axis {
            // Halfway into the post: anchored in it, and never on the axis where the
            // caps of two hooks at one height would share a vertex.
            pts.push(Vec3::new(0.0, 0.0, self.height) + d * (0.5 * post_radius));
        }
        let mut p = root;
        pts.push(p);
        let tilt = self.tilt_deg.to_radians();
        let bend = self.bend_deg.to_radians();
        for i in 1..n {
            // Elevation of segment i: tilt plus the bend accumulated so far (midpoint rule).
            let elev = tilt + bend * ((i as Real - 0.5) / (n - 1) as Real);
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
    pub fn build(&self) -> RackGeometry {
        let [bx, by, bz] = self.base_half;
        let base = box_mesh(Vec3::new(0.0, 0.0, bz), Vec3::new(bx, by, bz));
        let mut part_points = vec![base.vertices.clone()];
        let mut mesh = base;
        let (post, rings) = revolve(
            &[
                (0.0, 0.0),
                (self.post_radius, 0.0),
                (self.post_radius, self.post_height),
                (0.0, self.post_height),
            ],
            ROUND_SEGMENTS,
        );
        part_points.push(
            rings[1]
                .iter()
                .chain(rings[2].iter())
                .map(|&i| post.vertices[i as usize])
                .collect(),
        );
        mesh.append(&post);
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
