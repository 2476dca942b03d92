//! The procedural mug family (DESIGN §7).
//!
//! Mug frame: origin at the centre of the bottom, +z along the body axis
//! (toward the opening), handle toward +x, the handle loop in the y = 0 plane.

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::geometry::{Real, Vec3};
use crate::scene::mesh::{TriMesh, circle_profile, revolve, sweep};
use crate::scene::solid::ConvexPart;

/// Angular resolution of the body (mesh rings and wall parts share it).
pub const BODY_SEGMENTS: usize = 32;
/// Points along the handle centreline.
pub const HANDLE_POINTS: usize = 25;
/// Points around the handle tube's cross-section.
pub const HANDLE_TUBE_SEGMENTS: usize = 12;

/// Shape of the handle's centreline in the x–z plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HandleShape {
    /// A half-ellipse.
    Round,
    /// Flat outer side, rounded top and bottom.
    D,
    /// Rectangular with rounded corners.
    Square,
    /// Round but skewed: the bulge peaks near the top attachment.
    Offset,
}

impl HandleShape {
    pub const ALL: [HandleShape; 4] = [
        HandleShape::Round,
        HandleShape::D,
        HandleShape::Square,
        HandleShape::Offset,
    ];

    pub fn name(self) -> &'static str {
        match self {
            HandleShape::Round => "round",
            HandleShape::D => "D",
            HandleShape::Square => "square",
            HandleShape::Offset => "offset",
        }
    }
}

/// Every parameter of one mug (metres).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MugParams {
    /// Outer radius at the bottom.
    pub radius: Real,
    pub height: Real,
    /// Horizontal wall thickness.
    pub wall: Real,
    /// Thickness of the bottom.
    pub bottom: Real,
    /// Top outer radius ÷ bottom outer radius.
    pub taper: Real,
    pub handle_shape: HandleShape,
    /// Distance from the outer wall to the outermost point of the handle centreline.
    pub handle_reach: Real,
    /// Vertical distance between the handle's two attachment points.
    pub handle_span: Real,
    /// Height of the upper attachment point as a fraction of the body height.
    pub handle_top: Real,
    /// Radius of the handle tube.
    pub handle_radius: Real,
    /// Mass used by the physics simulation (kg).
    pub mass: Real,
}

/// Which split a mug belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MugSplit {
    /// Drawn from the family; the only split a dataset may be made from.
    Train,
    /// New instances of the same family (the paper's sense of "unseen"):
    /// never trained on.
    Unseen,
    /// Drawn from regions outside the family (squat and wide, tall and
    /// narrow, thick-handled): never trained on, reported apart.
    OutOfFamily,
    /// A user's own OBJ.
    User,
}

impl MugSplit {
    pub fn name(self) -> &'static str {
        match self {
            MugSplit::Train => "train",
            MugSplit::Unseen => "unseen",
            MugSplit::OutOfFamily => "out_of_family",
            MugSplit::User => "user",
        }
    }
}

/// A closed interval of a parameter.
type Range = (Real, Real);

/// A region of the mug parameter space. The handle is specified by what a
/// hook meets — the free opening (`clearance`, radius of the largest free
/// disk inside the loop) and the tube thickness — and placed anywhere from
/// low on the body to the rim; reach and span follow from them.
#[derive(Debug, Clone)]
pub struct MugRegion {
    pub radius: Range,
    pub height: Range,
    pub wall: Range,
    /// Top outer radius ÷ bottom outer radius: < 1 narrows, > 1 flares.
    pub taper: Range,
    /// Target radius of the free disk in the handle opening (m).
    pub clearance: Range,
    pub handle_radius: Range,
    /// Handle span ÷ the smallest span that keeps the opening's target.
    pub span_factor: Range,
    /// Where the handle sits in its feasible band: 0 = lowest, 1 = at the rim.
    pub placement: Range,
}

/// Smallest target clearance: the thickest rod of the standard racks (a
/// 12 × 8 mm bar) has a 7.2 mm bounding radius.
pub const MIN_CLEARANCE: Real = 0.0078;

impl MugRegion {
    /// The family every training mug and every unseen instance is drawn from.
    pub const FAMILY: MugRegion = MugRegion {
        radius: (0.028, 0.055),
        height: (0.060, 0.150),
        wall: (0.0025, 0.0070),
        taper: (0.85, 1.20),
        clearance: (MIN_CLEARANCE, 0.015),
        handle_radius: (0.0035, 0.0065),
        span_factor: (1.0, 1.5),
        placement: (0.0, 1.0),
    };
    /// Out-of-family regions, each disjoint from [`MugRegion::FAMILY`] in at
    /// least one parameter (cycled by mug index).
    pub const OUT_OF_FAMILY: [MugRegion; 3] = [
        // Squat and wide (a soup mug): radius and height both outside.
        MugRegion {
            radius: (0.058, 0.066),
            height: (0.050, 0.057),
            wall: (0.0035, 0.0060),
            taper: (0.95, 1.15),
            clearance: (MIN_CLEARANCE, 0.010),
            handle_radius: (0.0035, 0.0045),
            span_factor: (1.0, 1.1),
            placement: (0.3, 1.0),
        },
        // Tall and narrow (a latte glass with a handle).
        MugRegion {
            radius: (0.024, 0.027),
            height: (0.155, 0.175),
            wall: (0.0025, 0.0040),
            taper: (1.0, 1.15),
            clearance: (0.009, 0.014),
            handle_radius: (0.0040, 0.0060),
            span_factor: (1.2, 1.6),
            placement: (0.2, 0.9),
        },
        // A thick tube around a wide opening (a children's or camping mug).
        MugRegion {
            radius: (0.035, 0.050),
            height: (0.080, 0.120),
            wall: (0.0040, 0.0070),
            taper: (0.90, 1.10),
            clearance: (0.0155, 0.018),
            handle_radius: (0.0070, 0.0085),
            span_factor: (1.0, 1.2),
            placement: (0.0, 1.0),
        },
    ];

    /// Draw a mug's parameters from this region. The handle's span is shrunk
    /// (and with it the clearance target) only where the body is too short for it.
    pub fn sample<R: Rng + ?Sized>(&self, shape: HandleShape, rng: &mut R) -> MugParams {
        let mut u = |r: Range| rng.random_range(r.0..=r.1);
        let radius = u(self.radius);
        let height = u(self.height);
        let wall = u(self.wall);
        let taper = u(self.taper);
        let mut clearance = u(self.clearance);
        let mut handle_radius = u(self.handle_radius);
        let span_factor = u(self.span_factor);
        let placement = u(self.placement);
        let bottom = wall * 1.2;
        // The band the handle's centreline may occupy: above the floor, below the rim.
        let margin = 0.003;
        let band = |hr: Real| (bottom + hr + margin, height - hr - margin);
        let min_span = |c: Real, hr: Real| 2.0 * c + 2.0 * hr + 0.004;
        let (mut lo, mut hi) = band(handle_radius);
        if min_span(MIN_CLEARANCE, handle_radius) > hi - lo {
            // A short body: a thinner tube leaves room for the opening.
            handle_radius = self.handle_radius.0;
            (lo, hi) = band(handle_radius);
        }
        let room = hi - lo;
        let mut span = (min_span(clearance, handle_radius) * span_factor).min(room);
        if min_span(clearance, handle_radius) > span {
            clearance = ((span - 2.0 * handle_radius - 0.004) / 2.0).max(MIN_CLEARANCE);
            span = span.max(min_span(clearance, handle_radius).min(room));
        }
        let handle_reach = 2.0 * clearance + handle_radius + 0.002;
        let z_top = lo + span + placement * (room - span).max(0.0);
        // Mass of a ceramic mug (≈2.3 g/cm³) of this wall, rounded to grams.
        let mass = (ceramic_mass(radius, radius * taper, height, wall, bottom) * 1000.0).round() / 1000.0;
        MugParams {
            radius,
            height,
            wall,
            bottom,
            taper,
            handle_shape: shape,
            handle_reach,
            handle_span: span,
            handle_top: z_top / height,
            handle_radius,
            mass,
        }
    }

    /// Whether `p` lies inside this region's body ranges (radius, height,
    /// taper, wall) and handle tube range: the test of "out of family".
    pub fn contains_body(&self, p: &MugParams) -> bool {
        let within = |v: Real, r: Range| (r.0..=r.1).contains(&v);
        within(p.radius, self.radius)
            && within(p.height, self.height)
            && within(p.taper, self.taper)
            && within(p.wall, self.wall)
            && within(p.handle_radius, self.handle_radius)
    }
}

/// Approximate ceramic mass of a tapered cup (body only; the handle adds ~10 %).
fn ceramic_mass(r0: Real, r1: Real, h: Real, wall: Real, bottom: Real) -> Real {
    let rm = 0.5 * (r0 + r1);
    let shell = std::f32::consts::TAU * rm * wall * h + std::f32::consts::PI * r0 * r0 * bottom;
    shell * 2300.0 * 1.1
}

/// The generated geometry of one mug, before it is written to disk.
#[derive(Debug, Clone)]
pub struct MugGeometry {
    pub mesh: TriMesh,
    /// Point sets whose convex hulls are the solid's parts.
    pub part_points: Vec<Vec<Vec3>>,
    /// The handle centreline from the upper to the lower attachment.
    pub handle_centreline: Vec<Vec3>,
    /// The closed handle loop: the centreline plus the wall segment that closes it.
    pub handle_loop: Vec<Vec3>,
}

impl MugParams {
    pub fn top_radius(&self) -> Real {
        self.radius * self.taper
    }

    /// Outer radius of the body at height `z`.
    pub fn outer_radius_at(&self, z: Real) -> Real {
        self.radius + (self.top_radius() - self.radius) * (z / self.height)
    }

    /// Handle centreline in the x–z plane, from the upper attachment down to the lower.
    /// Both ends start half a wall inside the body so the tube is anchored in it.
    pub fn handle_centreline(&self) -> Vec<Vec3> {
        let z_top = self.handle_top * self.height;
        let z_bot = z_top - self.handle_span;
        let z_mid = 0.5 * (z_top + z_bot);
        let half = 0.5 * self.handle_span;
        // Exponents of a superellipse: 1 is an ellipse, smaller is boxier.
        let (px, pz) = match self.handle_shape {
            HandleShape::Round | HandleShape::Offset => (1.0, 1.0),
            HandleShape::D => (0.45, 0.8),
            HandleShape::Square => (0.22, 0.22),
        };
        (0..HANDLE_POINTS)
            .map(|i| {
                let mut s = i as Real / (HANDLE_POINTS - 1) as Real;
                if self.handle_shape == HandleShape::Offset {
                    // Warp the parameter so the bulge peaks in the upper part.
                    s = s.powf(0.6);
                }
                let a = std::f32::consts::PI * s;
                let c = a.cos();
                let z = z_mid + half * c.signum() * c.abs().powf(pz);
                let x_wall = self.outer_radius_at(z) - 0.5 * self.wall;
                let bulge = a.sin().max(0.0).powf(px);
                let mut x = x_wall + (self.handle_reach + 0.5 * self.wall) * bulge;
                if self.handle_shape == HandleShape::Offset {
                    // Lean the lower half back toward the body.
                    x -= 0.25 * self.handle_reach * bulge * (1.0 - c) * 0.5;
                }
                Vec3::new(x, 0.0, z)
            })
            .collect()
    }

    /// Build the mesh, its convex parts and the handle loop.
    pub fn build(&self) -> MugGeometry {
        let r0 = self.radius;
        let r1 = self.top_radius();
        let h = self.height;
        let inner_bottom = self.outer_radius_at(self.bottom) - self.wall;
        let profile = [
            (0.0, 0.0),
            (r0, 0.0),
            (r1, h),
            (r1 - self.wall, h),
            (inner_bottom, self.bottom),
            (0.0, self.bottom),
        ];
        let (mut mesh, rings) = revolve(&profile, BODY_SEGMENTS);
        let ring = |p: usize, k: usize| mesh.vertices[rings[p][k % BODY_SEGMENTS] as usize];
        let mut part_points = Vec::new();
        // The wall: one convex annular sector per angular segment.
        for k in 0..BODY_SEGMENTS {
            part_points.push(
                [1, 2, 3, 4]
                    .iter()
                    .flat_map(|&p| [ring(p, k), ring(p, k + 1)])
                    .collect(),
            );
        }
        // The bottom: a disk from the outer bottom ring to the inner floor ring.
        part_points.push(
            (0..BODY_SEGMENTS)
                .flat_map(|k| [ring(1, k), ring(4, k)])
                .collect(),
        );
        let centreline = self.handle_centreline();
        let (tube, tube_rings) = sweep(
            &centreline,
            &circle_profile(self.handle_radius, HANDLE_TUBE_SEGMENTS),
            Vec3::Y,
        );
        mesh.append(&tube);
        for w in tube_rings.windows(2) {
            part_points.push(w[0].iter().chain(w[1].iter()).copied().collect());
        }
        // Close the loop along the outer wall (straight in profile), bottom → top.
        let first = centreline[0];
        let last = centreline[centreline.len() - 1];
        let mut handle_loop = centreline.clone();
        let closing = 6;
        for i in 1..closing {
            let t = i as Real / closing as Real;
            let z = last.z + (first.z - last.z) * t;
            handle_loop.push(Vec3::new(self.outer_radius_at(z), 0.0, z));
        }
        MugGeometry {
            mesh,
            part_points,
            handle_centreline: centreline,
            handle_loop,
        }
    }
}

/// Builds the convex parts of a point-set list, failing on a degenerate set.
pub fn parts_from_points(points: &[Vec<Vec3>]) -> Option<Vec<ConvexPart>> {
    points.iter().map(|p| ConvexPart::from_points(p)).collect()
}
