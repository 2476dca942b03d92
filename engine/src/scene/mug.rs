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
    /// Drawn from the training region of the parameter space.
    Train,
    /// Drawn from the held-out region: never seen in training.
    Unseen,
    /// A user's own OBJ.
    User,
}

/// A closed interval of a parameter.
type Range = (Real, Real);

/// A region of the mug parameter space. The training and unseen regions are
/// disjoint in radius, height, taper and handle reach, so "unseen" mugs are
/// new shapes, not new samples of the same distribution.
#[derive(Debug, Clone)]
pub struct MugRegion {
    pub radius: Range,
    pub height: Range,
    pub wall: Range,
    pub taper: Range,
    pub handle_reach: Range,
    pub handle_span_frac: Range,
    pub handle_radius: Range,
}

impl MugRegion {
    pub const TRAIN: MugRegion = MugRegion {
        radius: (0.034, 0.042),
        height: (0.085, 0.105),
        wall: (0.0035, 0.0055),
        taper: (1.0, 1.12),
        handle_reach: (0.022, 0.029),
        handle_span_frac: (0.50, 0.62),
        handle_radius: (0.0040, 0.0050),
    };
    pub const UNSEEN: MugRegion = MugRegion {
        radius: (0.044, 0.050),
        height: (0.070, 0.082),
        wall: (0.0055, 0.0070),
        taper: (0.88, 0.97),
        handle_reach: (0.030, 0.035),
        handle_span_frac: (0.62, 0.70),
        handle_radius: (0.0050, 0.0058),
    };

    /// Draw a mug's parameters from this region.
    pub fn sample<R: Rng + ?Sized>(&self, shape: HandleShape, rng: &mut R) -> MugParams {
        let mut u = |r: Range| rng.random_range(r.0..=r.1);
        let radius = u(self.radius);
        let height = u(self.height);
        let wall = u(self.wall);
        let taper = u(self.taper);
        let handle_reach = u(self.handle_reach);
        let span_frac = u(self.handle_span_frac);
        let handle_radius = u(self.handle_radius);
        let bottom = wall * 1.2;
        let top = if shape == HandleShape::Offset { 0.90 } else { 0.84 };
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
            handle_span: span_frac * height,
            handle_top: top,
            handle_radius,
            mass,
        }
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
