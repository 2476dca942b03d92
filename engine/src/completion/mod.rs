//! Completing an unknown mug from the points a camera saw (DESIGN §9).
//!
//! A request without a mesh gives GDC only the observed cloud, in the mug frame
//! (body axis +z, bottom at the origin, handle toward +x in the plane y = 0).
//! One depth camera sees about a quarter of the surface: the far wall, the far
//! side of the handle tube and, from the front, the inner face of the handle
//! loop — the face that bounds the opening the hook must pass — are hidden. A
//! collision model made of the visible points alone lets a rod sink into the
//! hidden side of the tube unflagged. Two facts about mugs complete it:
//!
//! - **The body is a solid of revolution.** Its outer radius per height comes
//!   from the points seen anywhere around it, outside the handle's sector. The
//!   cavity is *not* modelled (a single view rarely shows the wall's thickness):
//!   the body is solid up to its rim, which is conservative — a hook never needs
//!   to enter the cup to hang it.
//! - **The handle is a tube whose loop lies in the mug's plane y = 0**, so it is
//!   mirror-symmetric: the model is a round tube of radius ρ about a centreline
//!   in that plane. A visible tube point at height |y| above the plane lies
//!   s = √(ρ² − y²) from the tube's centreline in xz (0 on the side faces, ρ on
//!   the front face); the centreline is placed s from the point, on the side
//!   that faces the camera or where the other points of the tube lie (inward,
//!   toward the opening, when they give no side: a front view sees the loop's
//!   outer face), then smoothed across the loop by its neighbours' median.
//!   [`param_loop`] fits the whole loop — attachment to attachment, the parts
//!   the view missed included — from a few numbers, with ρ and the plane's
//!   offset from y = 0; where it declines, the per-point centres start
//!   [`loop_fit`], which fits one smooth centreline and ρ to all the points
//!   at once (each per-point centre scatters by millimetres; either fit
//!   averages over hundreds of points); the footprint
//!   is the union of disks of radius ρ around the centreline's samples, and
//!   a point at height y above the loop's plane lies in the tube when its
//!   projection is within √(ρ² − y²) of one.
//!
//! The frame it is given is never exact (estimated from the same cloud, or
//! measured by the user's perception), so the body's axis is first refitted
//! to the wall's points ([`refit`]) and the model built about it; and the
//! handle's plane may be turned about that axis — the frame's +x missing the
//! handle by degrees — so [`param_loop`] fits the plane's turn with the loop,
//! and when it is turned the model is built again in the frame whose +x
//! points along it (the slab, the opening and the network all take +x for
//! the handle's direction: on training mugs a frame turned by 6° lost a
//! quarter of the trials a true one won).
//!
//! Flying pixels (isolated points far off the surface) would put a tube across
//! the opening, so a point counts only with [`MIN_NEIGHBOURS`] others within
//! [`NEIGHBOUR_RADIUS`] (twice the cloud's spacing when it is sparser). `margin` grows every part of the model to cover sensor
//! noise. The model's accuracy against the true meshes is measured by the
//! confusion test in `lab/tests/completion.rs` and reported in EVAL.md.
//!
//! What it cannot do: complete a handle the camera did not see at all (a view
//! from behind the mug). Then only the body is modelled, and the answer's
//! overlap flag cannot speak for the handle.

use std::collections::HashMap;

use crate::geometry::{Pose, Real, Vec3};

mod interior;
mod loop_fit;
mod opening;
mod param_loop;
pub(crate) mod refit;

/// Fewest handle points for the handle to count as seen
/// ([`CompletedMug::handle_seen`]); the evaluation's truth (`judge::handle_seen`)
/// asks as many points on the handle's free tube.
pub const HANDLE_SEEN_POINTS: usize = 10;
/// Height bins of the body profile (m).
const BIN: Real = 0.004;
/// Footprint grid of the handle (m).
const CELL: Real = 0.001;
/// The most cells the handle's footprint spans along x or z (25 cm).
const MAX_FOOTPRINT_CELLS: usize = 250;

/// How many room levels, 1 mm apart, [`CompletedMug::centring_shifts`] offers.
pub const CENTRING_ROOM_STEPS: usize = 4;
/// Outlier rejection: a point needs this many other points this close (m).
pub const MIN_NEIGHBOURS: usize = 2;
pub const NEIGHBOUR_RADIUS: Real = 0.006;
/// Half-angle of the sector around +x that may hold the handle (body points
/// are taken outside it).
const HANDLE_SECTOR_DEG: Real = 55.0;

/// Whether `p` (mug frame) lies in the sector around +x that may hold the
/// handle ([`HANDLE_SECTOR_DEG`]); the wall is what lies outside it.
pub(crate) fn in_handle_sector(p: &Vec3) -> bool {
    p.y.atan2(p.x).abs() <= HANDLE_SECTOR_DEG.to_radians()
}
/// A point counts as handle when it stands this far out of the body (m).
const HANDLE_STANDOFF: Real = 0.002;
/// A footprint cell belongs to the handle when this many points' disks cover
/// it: one noisy point cannot push the boundary into the opening.
const VOTES: usize = 2;
/// The tube's radius is this quantile of the handle points' distances from
/// the plane y = 0 (side-face points lie at the radius, front-face points
/// inside it; noise makes the quantile a little larger than the radius).
const TUBE_QUANTILE: Real = 0.9;
/// The sensor noise the handle's centreline placement allows for (m): about
/// 1.5 σ of a 1 mm depth camera.
const NOISE_ALLOWANCE: Real = 0.0015;
/// Wall points for the axis refit lie this high above the bottom (m): below
/// it, the bottom's rounded edge is no wall.
pub(crate) const WALL_ABOVE: Real = 0.006;
/// Thinnest and thickest tube half-width accepted from the points (m).
const RHO_RANGE: (Real, Real) = (0.002, 0.012);

/// The handle's tube: a footprint in the xz-plane (the union of disks of
/// radius `half_width` around the centreline points) swept round — a point
/// at height y lies in it when its projection lies within √(r² − y²) of a
/// centreline point, inside the slab |y| ≤ `half_width`.
#[derive(Debug, Clone)]
struct HandleSlab {
    x0: Real,
    z0: Real,
    nx: usize,
    nz: usize,
    /// Per cell: how deep the cell centre lies inside the footprint (m, ≤ 0 outside).
    depth: Vec<Real>,
    /// Per block of [`BLOCK`]² cells: the deepest of its cells (row-major,
    /// `nbx` blocks a row), so a region can be ruled out without its cells.
    block_max: Vec<Real>,
    nbx: usize,
    half_width: Real,
    /// The loop's plane is y = `y0` ([`param_loop`] fits it; 0 otherwise).
    y0: Real,
    /// The plane's turn about +z the loop's fit found (rad; 0 unless asked
    /// for): the slab is built unturned, and a turn of [`YAW_REBUILD`] or
    /// more has the model built again in the turned frame.
    yaw: Real,
}

impl HandleSlab {
    /// Height of a model-frame point above the loop's plane.
    #[inline]
    fn height_of(&self, p: Vec3) -> Real {
        p.y - self.y0
    }

    fn depth_at(&self, p: Vec3) -> Real {
        let y = self.height_of(p);
        let slab = self.half_width - y.abs();
        if slab <= 0.0 {
            return slab;
        }
        let (i, k) = (((p.x - self.x0) / CELL).floor(), ((p.z - self.z0) / CELL).floor());
        if i < 0.0 || k < 0.0 || i as usize >= self.nx || k as usize >= self.nz {
            return -1.0;
        }
        let footprint = self.depth[k as usize * self.nx + i as usize];
        if footprint <= 0.0 {
            return footprint.min(slab);
        }
        // The tube is round: a point at height y above the loop's plane whose
        // xz-projection lies r − f from the centreline (f = its footprint
        // depth) lies √((r − f)² + y²) from it. Never deeper than the slab
        // |y| ≤ r nor than f, so the bounds of `max_depth_in` still hold.
        let r = self.half_width;
        r - (r - footprint).hypot(y)
    }

    /// `depth_at(p) > tol` for `tol ≥ 0`, without the square root where a
    /// bound already answers: the depth is never above the slab's nor the
    /// footprint's (see `depth_at`).
    fn deeper_than(&self, p: Vec3, tol: Real) -> bool {
        let y = self.height_of(p);
        if self.half_width - y.abs() <= tol {
            return false;
        }
        // floor(f) < 0 ⇔ f < 0, and for f ≥ 0 (or NaN) the cast truncates as
        // floor would: the cells `depth_at` reads, without a call to floorf.
        let (fi, fk) = ((p.x - self.x0) / CELL, (p.z - self.z0) / CELL);
        if fi < 0.0 || fk < 0.0 {
            return false;
        }
        let (i, k) = (fi as usize, fk as usize);
        if i >= self.nx || k >= self.nz {
            return false;
        }
        let footprint = self.depth[k * self.nx + i];
        if footprint <= tol {
            return false;
        }
        let r = self.half_width;
        exceeds_by_hypot(r, r - footprint, y, tol)
    }

    /// The deepest footprint cell a point with `x ∈ [x_lo, x_hi]`,
    /// `z ∈ [z_lo, z_hi]` can fall in (−1 when the region misses the grid).
    fn max_depth_in(&self, x: (Real, Real), z: (Real, Real)) -> Real {
        let cell = |v: Real, o: Real, n: usize| ((v - o) / CELL).floor().clamp(-1.0, n as Real) as isize;
        let (i0, i1) = (cell(x.0, self.x0, self.nx), cell(x.1, self.x0, self.nx));
        let (k0, k1) = (cell(z.0, self.z0, self.nz), cell(z.1, self.z0, self.nz));
        let (nx, nz) = (self.nx as isize, self.nz as isize);
        if i1 < 0 || k1 < 0 || i0 >= nx || k0 >= nz {
            return -1.0;
        }
        let block = |i: isize| i.clamp(0, isize::MAX) as usize / BLOCK;
        let (b_i0, b_i1) = (block(i0), block(i1.min(nx - 1)));
        let (b_k0, b_k1) = (block(k0), block(k1.min(nz - 1)));
        let mut deepest: Real = -1.0;
        for bk in b_k0..=b_k1 {
            for bi in b_i0..=b_i1 {
                deepest = deepest.max(self.block_max[bk * self.nbx + bi]);
            }
        }
        deepest
    }
}

/// `r − a.hypot(b) > tol`, bit for bit, with the square root (a call to
/// libm's hypotf, a tenth of an unknown mug's overlap test) taken only when
/// the squared distance lies within [`HYPOT_BAND`] of the boundary: beyond it
/// the rounding of either form (≲ 10⁻⁸ m at mug sizes) cannot decide.
#[inline]
fn exceeds_by_hypot(r: Real, a: Real, b: Real, tol: Real) -> bool {
    let room = r - tol;
    if room <= 0.0 {
        // r ≤ tol, and r − hypot ≤ r (rounding is monotone).
        return false;
    }
    let q = a * a + b * b;
    if room > HYPOT_BAND {
        let (inner, outer) = (room - HYPOT_BAND, room + HYPOT_BAND);
        if q < inner * inner {
            return true;
        }
        if q > outer * outer {
            return false;
        }
    }
    r - a.hypot(b) > tol
}

/// Half-width (m) of the band about the boundary where [`exceeds_by_hypot`]
/// asks the square root: a hundred times the rounding of either form.
const HYPOT_BAND: Real = 1e-6;

/// A handle point's neighbourhood in the loop's plane: the points within
/// `reach` of it in xz (itself included, in index order), and the unit normal
/// across their principal direction.
struct Neighbourhood {
    near: Vec<usize>,
    normal: (Real, Real),
}

/// Every point's [`Neighbourhood`], computed once: the centreline placement
/// and its smoothing both read them.
fn neighbourhoods(proj: &[(Real, Real)], reach: Real) -> Vec<Neighbourhood> {
    proj.iter()
        .map(|&(x, z)| {
            let near: Vec<usize> = (0..proj.len())
                .filter(|&j| (proj[j].0 - x).hypot(proj[j].1 - z) <= reach)
                .collect();
            let (sxx, sxz, szz) = near.iter().fold((0.0, 0.0, 0.0), |a, &j| {
                let d = (proj[j].0 - x, proj[j].1 - z);
                (a.0 + d.0 * d.0, a.1 + d.0 * d.1, a.2 + d.1 * d.1)
            });
            let angle = 0.5 * (2.0 * sxz).atan2(sxx - szz);
            Neighbourhood {
                near,
                normal: (-angle.sin(), angle.cos()),
            }
        })
        .collect()
}

/// Each centreline point moved across the loop (along its point's
/// neighbourhood normal) by the median of its neighbours' centres' offsets:
/// the centreline is one smooth curve, but each point's own estimate scatters
/// by a few millimetres (1 mm depth noise on a 3–6 mm tube), and the
/// footprint, a union of disks, would reach as far into the opening as the
/// worst of them. The median also outvotes a point placed on the wrong side
/// of the tube.
fn smooth_along_the_loop(hoods: &[Neighbourhood], centres: &[(Real, Real)]) -> Vec<(Real, Real)> {
    let mut offsets: Vec<Real> = Vec::new();
    hoods
        .iter()
        .zip(centres)
        .map(|(hood, &(cx, cz))| {
            if hood.near.len() < 3 {
                return (cx, cz);
            }
            let normal = hood.normal;
            offsets.clear();
            offsets.extend(
                hood.near
                    .iter()
                    .map(|&j| (centres[j].0 - cx) * normal.0 + (centres[j].1 - cz) * normal.1),
            );
            let m = quantile(&mut offsets, 0.5).unwrap_or(0.0);
            (cx + m * normal.0, cz + m * normal.1)
        })
        .collect()
}

/// Footprint cells per side of a [`HandleSlab::block_max`] block.
const BLOCK: usize = 8;
/// Slack of the region bounds (m): far above the rounding of a rigid map of
/// points a metre from the origin, far below any depth that matters.
const BOUND_SLACK: Real = 1e-5;

/// An unknown mug completed from its observed cloud (mug frame).
#[derive(Debug, Clone)]
pub struct CompletedMug {
    /// From the given mug frame into the one the model is built in: the
    /// body axis refitted onto +z ([`refit`]).
    to_local: Pose,
    /// Outer radius (margin included) of each [`BIN`]-high slice from z = 0.
    radius: Vec<Real>,
    /// Rim height, margin included.
    height: Real,
    margin: Real,
    handle: Option<HandleSlab>,
    lo: Vec3,
    hi: Vec3,
    /// Cells of the model's box that may hold an interior point: the first
    /// question of [`Self::deeper_than_local`] (built last, from the rest).
    interior: interior::InteriorCells,
    /// The handle's enclosed opening, when its loop closes (built last).
    opening: Option<opening::Opening>,
    /// Points kept after outlier rejection, and how many were handle points.
    pub kept: usize,
    pub handle_points: usize,
}

/// Which points have at least [`MIN_NEIGHBOURS`] others within
/// [`NEIGHBOUR_RADIUS`] — or, when that would drop more than a tenth of a
/// sparse cloud (1024 points over a mug's whole surface lie about 7 mm
/// apart), within twice their median spacing at that rank.
///
/// Cost is bounded on any input (the request path runs it before GDC checks
/// the deadline): the spacing is measured on at most [`SPACING_PROBES`]
/// evenly spaced points, and neighbour counting stops at [`MIN_NEIGHBOURS`].
fn supported(points: &[Vec3]) -> Vec<bool> {
    let keep = supported_within(points, NEIGHBOUR_RADIUS);
    if keep.iter().filter(|k| **k).count() * 10 >= points.len() * 9 {
        return keep;
    }
    let stride = points.len().div_ceil(SPACING_PROBES).max(1);
    let mut spacing: Vec<Real> = (0..points.len())
        .step_by(stride)
        .map(|i| nth_neighbour_distance(points, i, MIN_NEIGHBOURS))
        .collect();
    let radius = 2.0 * quantile(&mut spacing, 0.5).unwrap_or(NEIGHBOUR_RADIUS);
    // A cloud scattered through a cube has a huge spacing; the cap keeps the
    // hash grid's cells small enough to mean "a neighbour" (and cheap).
    supported_within(points, radius.clamp(NEIGHBOUR_RADIUS, MAX_NEIGHBOUR_RADIUS))
}

/// How many points the sparse-cloud spacing is measured on (each costs one
/// pass over the cloud).
const SPACING_PROBES: usize = 128;
/// The widest neighbourhood a sparse cloud's points may be supported within (m).
const MAX_NEIGHBOUR_RADIUS: Real = 0.02;

/// Distance from point `i` to its `n`-th nearest other point (one pass).
fn nth_neighbour_distance(points: &[Vec3], i: usize, n: usize) -> Real {
    let mut d: Vec<Real> = points
        .iter()
        .enumerate()
        .filter(|(j, _)| *j != i)
        .map(|(_, q)| q.distance(points[i]))
        .collect();
    if d.len() < n {
        return Real::INFINITY;
    }
    d.select_nth_unstable_by(n - 1, Real::total_cmp);
    d[n - 1]
}

/// Which points have at least [`MIN_NEIGHBOURS`] others within `radius` (a
/// hash grid of that cell size).
fn supported_within(points: &[Vec3], radius: Real) -> Vec<bool> {
    let key = |p: Vec3| {
        let c = (p / radius).floor();
        (c.x as i64, c.y as i64, c.z as i64)
    };
    // Fx, not SipHash: the keys are our own cell indices (no untrusted
    // hashing to defend against), and only lookups read the map, so the
    // hasher cannot change the answer.
    let mut grid: HashMap<(i64, i64, i64), Vec<usize>, rustc_hash::FxBuildHasher> = HashMap::default();
    for (i, p) in points.iter().enumerate() {
        grid.entry(key(*p)).or_default().push(i);
    }
    let r2 = radius * radius;
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (a, b, c) = key(*p);
            // Stops at MIN_NEIGHBOURS: a cloud piled into one cell costs
            // O(n), not O(n²).
            (-1..=1)
                .flat_map(|da| (-1..=1).flat_map(move |db| (-1..=1).map(move |dc| (a + da, b + db, c + dc))))
                .filter_map(|cell| grid.get(&cell))
                .flat_map(|v| v.iter())
                .filter(|&&j| j != i && points[j].distance_squared(*p) <= r2)
                .take(MIN_NEIGHBOURS)
                .count()
                >= MIN_NEIGHBOURS
        })
        .collect()
}

/// The direction toward the camera (mug frame) of a single view, from the
/// body points it saw: every visible point's surface normal faces the camera,
/// so their mean points at it. Outer-wall points face radially out, the
/// bottom's underside down, points inside the cup (its far inner wall and
/// inner bottom, seen over the rim) radially in and up. `None` when the
/// normals cancel out — a cloud of the whole surface, with no one camera.
fn view_direction(body: &[Vec3], radius: &dyn Fn(Real) -> Real, rim: Real) -> Option<Vec3> {
    let mut sum = Vec3::ZERO;
    for p in body {
        let r = p.x.hypot(p.y);
        let radial = if r > 1e-6 {
            Vec3::new(p.x / r, p.y / r, 0.0)
        } else {
            Vec3::ZERO
        };
        let wall = radius(p.z);
        let n = if r >= wall - 0.0025 {
            radial
        } else if p.z < 0.002 {
            -Vec3::Z
        } else if p.z < rim - 0.002 {
            (Vec3::Z - radial).normalize()
        } else {
            Vec3::Z
        };
        sum += n;
    }
    let mean = sum / body.len().max(1) as Real;
    (mean.length() > 0.3).then(|| mean.normalize())
}

/// `q`-quantile of `v` (reordered in place); `None` when empty.
fn quantile(v: &mut [Real], q: Real) -> Option<Real> {
    if v.is_empty() {
        return None;
    }
    // The element a sort would put there (a total order: equal means the
    // same bits), without sorting the rest.
    let at = ((v.len() - 1) as Real * q).round() as usize;
    Some(*v.select_nth_unstable_by(at, Real::total_cmp).1)
}

/// A fitted turn of the handle's plane smaller than this (rad) is left in
/// the loop's fit; a larger one turns the frame and the model is built again.
const YAW_REBUILD: Real = 0.01;

impl CompletedMug {
    /// Complete the mug seen as `cloud` (mug frame); `margin` (m) grows the
    /// model everywhere. Returns `None` when fewer than 16 points survive
    /// outlier rejection (the pipeline refuses such clouds earlier).
    ///
    /// The model is built about a body axis refitted from the points
    /// ([`refit`]): the given frame only has to be near the mug's.
    pub fn from_cloud(cloud: &[Vec3], margin: Real) -> Option<CompletedMug> {
        Self::build(cloud, margin, true, true)
    }

    /// [`Self::from_cloud`] trusting the given frame exactly (no refit): what
    /// the refit is measured against.
    pub fn from_cloud_in_given_frame(cloud: &[Vec3], margin: Real) -> Option<CompletedMug> {
        Self::build(cloud, margin, false, true)
    }

    /// [`Self::from_cloud`] with the handle's centreline made of the
    /// per-point estimates alone, not the one curve fitted to them
    /// ([`loop_fit`]): the model the fit is measured against.
    pub fn from_cloud_per_point_centreline(cloud: &[Vec3], margin: Real) -> Option<CompletedMug> {
        Self::build(cloud, margin, true, false)
    }

    fn build(cloud: &[Vec3], margin: Real, refit: bool, fit_loop: bool) -> Option<CompletedMug> {
        let keep = supported(cloud);
        let pts: Vec<Vec3> = cloud
            .iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(p, _)| *p)
            .collect();
        if pts.len() < 16 {
            return None;
        }
        // Refit the axis from the wall, then work in that frame.
        let axis = if refit {
            let wall: Vec<Vec3> = pts
                .iter()
                .copied()
                .filter(|p| !in_handle_sector(p) && p.z > WALL_ABOVE)
                .collect();
            refit::body_axis(&wall, &pts)
        } else {
            Pose::IDENTITY
        };
        let pts: Vec<Vec3> = pts.iter().map(|p| axis.inverse_transform_point(*p)).collect();
        // The handle's plane may be turned about the axis (the frame's +x
        // missing the handle by degrees): the loop's fit finds the turn
        // ([`param_loop`]), and the model is built again in the frame whose
        // +x points along the plane.
        // Only the model that is kept gets its interior and opening (the
        // costly parts): the first shape of a turned plane needs neither.
        let (mug, yaw) = Self::shape(&pts, axis, margin, fit_loop, refit)?;
        let Some(yaw) = yaw else {
            return Some(mug.with_cells());
        };
        let turn = Pose::from_parts(Vec3::ZERO, crate::geometry::Rot::from_rotation_z(yaw));
        let turned: Vec<Vec3> = pts.iter().map(|p| turn.inverse_transform_point(*p)).collect();
        let frame = crate::geometry::compose(&axis, &turn);
        let kept = Self::shape(&turned, frame, margin, fit_loop, false).map_or(mug, |m| m.0);
        Some(kept.with_cells())
    }

    /// The model with its interior cells and opening, computed from its
    /// body and handle ([`Self::shape`] leaves them empty).
    fn with_cells(mut self) -> CompletedMug {
        self.interior = interior::InteriorCells::new(&self);
        self.opening = opening::Opening::of(&self);
        self
    }

    /// The model of the points `pts`, given in the frame `axis` (the given
    /// frame's map to it is `axis.inverse()`), and, with `fit_yaw`, the turn
    /// about +z of the handle's plane the loop's fit found, when it is at
    /// least [`YAW_REBUILD`]. The interior cells and the opening are left
    /// empty ([`Self::with_cells`] fills them).
    fn shape(
        pts: &[Vec3],
        axis: Pose,
        margin: Real,
        fit_loop: bool,
        fit_yaw: bool,
    ) -> Option<(CompletedMug, Option<Real>)> {
        // Body points: outside the handle's sector, or farther from the plane
        // y = 0 than any handle tube reaches (the body is round, so they
        // inform its radius as well as any).
        let mut body: Vec<Vec3> = pts
            .iter()
            .copied()
            .filter(|p| !in_handle_sector(p) || p.y.abs() > RHO_RANGE.1)
            .collect();
        if body.len() < 16 {
            // A view that shows only the handle's side: every point informs the body.
            body = pts.to_vec();
        }
        // Rim: the highest body points (a robust maximum).
        let mut hs: Vec<Real> = body.iter().map(|p| p.z).collect();
        let rim = quantile(&mut hs, 0.99).unwrap_or(0.0).max(BIN);
        let bins = (rim / BIN).ceil() as usize + 1;
        // Per slice, the second-largest radius (one stray point does not count).
        let mut top2 = vec![(Real::NEG_INFINITY, Real::NEG_INFINITY); bins];
        for p in &body {
            if p.z < -margin - BIN {
                continue;
            }
            let b = ((p.z.max(0.0)) / BIN).floor() as usize;
            let Some(t) = top2.get_mut(b) else { continue };
            let r = p.x.hypot(p.y);
            if r > t.0 {
                *t = (r, t.0);
            } else if r > t.1 {
                t.1 = r;
            }
        }
        let observed: Vec<Option<Real>> = top2
            .iter()
            .map(|&(a, b)| {
                if b.is_finite() {
                    Some(b)
                } else {
                    a.is_finite().then_some(a)
                }
            })
            .collect();
        // Unobserved slices: interpolate between the nearest observed ones.
        let known: Vec<(usize, Real)> = observed
            .iter()
            .enumerate()
            .filter_map(|(i, r)| r.map(|r| (i, r)))
            .collect();
        if known.is_empty() {
            return None;
        }
        let filled: Vec<Real> = (0..bins)
            .map(|i| {
                let after = known.partition_point(|&(j, _)| j < i);
                match (after.checked_sub(1).map(|k| known[k]), known.get(after)) {
                    (_, Some(&(j, r))) if j == i => r,
                    (Some((j0, r0)), Some(&(j1, r1))) => {
                        r0 + (r1 - r0) * (i - j0) as Real / (j1 - j0) as Real
                    }
                    (Some((_, r)), None) | (None, Some(&(_, r))) => r,
                    (None, None) => unreachable!("known is not empty"),
                }
            })
            .collect();
        // Each slice takes the widest of itself and its neighbours (noise, slope).
        let radius: Vec<Real> = (0..bins)
            .map(|i| {
                let lo = i.saturating_sub(1);
                let hi = (i + 1).min(bins - 1);
                filled[lo..=hi].iter().copied().fold(0.0, Real::max) + margin
            })
            .collect();
        let body_radius = |z: Real| radius[((z.max(0.0) / BIN) as usize).min(bins - 1)] - margin;
        // Handle points: in the sector, standing clear of the body.
        let handle_pts: Vec<Vec3> = pts
            .iter()
            .copied()
            .filter(|p| {
                p.x > 0.0
                    && in_handle_sector(p)
                    && p.y.abs() <= RHO_RANGE.1
                    && p.z > -margin
                    && p.x.hypot(p.y) > body_radius(p.z) + HANDLE_STANDOFF
            })
            .collect();
        let view = view_direction(&body, &body_radius, rim);
        let standoff: Vec<Real> = handle_pts
            .iter()
            .map(|p| p.x.hypot(p.y) - body_radius(p.z))
            .collect();
        // The loop runs around the wall's point at the handle's mid-height.
        let mut zs: Vec<Real> = handle_pts.iter().map(|p| p.z).collect();
        let pivot = quantile(&mut zs, 0.5).map(|z| (body_radius(z), z));
        // The body's outer radius between the slices' centres, for the
        // handle's parametric loop: continuous, so the fit's derivatives are.
        let wall = |z: f64| -> f64 {
            let t = (z / BIN as f64 - 0.5).clamp(0.0, (bins - 1) as f64);
            let (i, f) = (t.floor() as usize, t.fract());
            let j = (i + 1).min(bins - 1);
            (radius[i] as f64 * (1.0 - f) + radius[j] as f64 * f) - margin as f64
        };
        let handle = Self::handle_slab(
            &handle_pts,
            &standoff,
            view,
            margin,
            pivot.filter(|_| fit_loop),
            fit_loop.then_some(&wall as &dyn Fn(f64) -> f64),
            fit_yaw,
        );
        let r_max = radius.iter().copied().fold(0.0, Real::max);
        let mut lo = Vec3::new(-r_max, -r_max, -margin);
        let mut hi = Vec3::new(r_max, r_max, rim + margin);
        if let Some(h) = &handle {
            lo = lo.min(Vec3::new(h.x0, h.y0 - h.half_width, h.z0));
            hi = hi.max(Vec3::new(
                h.x0 + h.nx as Real * CELL,
                h.y0 + h.half_width,
                h.z0 + h.nz as Real * CELL,
            ));
        }
        let mug = CompletedMug {
            to_local: axis.inverse(),
            radius,
            height: rim + margin,
            margin,
            handle,
            lo,
            hi,
            interior: interior::InteriorCells::none(),
            opening: None,
            kept: pts.len(),
            handle_points: handle_pts.len(),
        };
        let yaw = mug
            .handle
            .as_ref()
            .map(|h| h.yaw)
            .filter(|y| y.abs() >= YAW_REBUILD);
        Some((mug, yaw))
    }

    fn handle_slab(
        points: &[Vec3],
        standoff: &[Real],
        view: Option<Vec3>,
        margin: Real,
        loop_pivot: Option<(Real, Real)>,
        wall: Option<&dyn Fn(f64) -> f64>,
        fit_yaw: bool,
    ) -> Option<HandleSlab> {
        if points.len() < 3 {
            return None;
        }
        // The tube's radius from the outer half of the handle only: near the
        // attachments, points of the body (its radius is an estimate too)
        // stand a little out of it at any |y| and would widen the tube.
        let far = quantile(&mut standoff.to_vec(), 0.95).unwrap_or(0.0) * 0.5;
        let mut ys: Vec<Real> = points
            .iter()
            .zip(standoff)
            .filter(|(_, s)| **s >= far)
            .map(|(p, _)| p.y.abs())
            .collect();
        if ys.len() < 3 {
            ys = points.iter().map(|p| p.y.abs()).collect();
        }
        let rho = quantile(&mut ys, TUBE_QUANTILE)?.clamp(RHO_RANGE.0, RHO_RANGE.1);
        let proj: Vec<(Real, Real)> = points.iter().map(|p| (p.x, p.z)).collect();
        let n = proj.len() as Real;
        let centroid = proj
            .iter()
            .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
        // Centreline points: s from each point along the loop's in-plane
        // normal there (from the neighbours' spread), on the side that makes
        // the point face the camera; when the view cannot tell (no single view,
        // or a normal across the line of sight), on the side where the
        // neighbours lie, and else toward the loop's centre (the opening).
        let reach = 2.0 * rho + 0.002;
        let hoods = neighbourhoods(&proj, reach);
        let centres: Vec<(Real, Real)> = points
            .iter()
            .zip(&proj)
            .zip(&hoods)
            .map(|((p, &(x, z)), hood)| {
                // |y| is noisy: a side-face point that noise moved 1 mm toward
                // the plane would be shifted √(2ρ) mm, so |y| is taken the noise
                // allowance larger. (Shrinking ρ instead, as before, pulled
                // every front-face point's centre 1.5 mm outward, and the
                // footprint short of the loop's inner face by as much.)
                let y = p.y.abs() + NOISE_ALLOWANCE;
                let s = (rho * rho - y * y).max(0.0).sqrt();
                if s < 1e-4 {
                    return (x, z);
                }
                let near = &hood.near;
                let mut normal = hood.normal;
                if near.len() < 3 {
                    let (dx, dz) = (centroid.0 - x, centroid.1 - z);
                    let len = dx.hypot(dz).max(1e-9);
                    normal = (dx / len, dz / len);
                }
                // Orient it toward the loop's centre.
                if (centroid.0 - x) * normal.0 + (centroid.1 - z) * normal.1 < 0.0 {
                    normal = (-normal.0, -normal.1);
                }
                let toward = |side: Real| (x + side * s * normal.0, z + side * s * normal.1);
                if let Some(d) = view {
                    // The surface normal at p is p − c (over ρ): it must face the camera.
                    let facing = |side: Real| -side * s * (normal.0 * d.x + normal.1 * d.z) + p.y * d.y;
                    let (inward, outward) = (facing(1.0), facing(-1.0));
                    if (inward - outward).abs() > 0.3 * s {
                        return toward(if inward > outward { 1.0 } else { -1.0 });
                    }
                }
                let spread: Real = near
                    .iter()
                    .map(|&j| (proj[j].0 - x) * normal.0 + (proj[j].1 - z) * normal.1)
                    .sum::<Real>()
                    / near.len().max(1) as Real;
                toward(if spread < -0.5 * s { -1.0 } else { 1.0 })
            })
            .collect();
        let centres = smooth_along_the_loop(&hoods, &centres);
        // The whole loop from a few parameters where it explains the points
        // (it models the parts the view missed, and the plane's offset);
        // else one spline through them; else the per-point centres.
        let whole = wall.and_then(|w| param_loop::fit(points, rho, RHO_RANGE, w, fit_yaw));
        let spline = || loop_pivot.and_then(|pivot| loop_fit::fit(points, &centres, rho, RHO_RANGE, pivot));
        let (centres, rho, y0, yaw) = match whole.or_else(spline) {
            Some(fit) => (fit.centres, fit.rho, fit.plane_offset, fit.yaw),
            None => (centres, rho, 0.0, 0.0),
        };
        let r = rho + margin;
        let (mut x0, mut z0, mut x1, mut z1) = (
            Real::INFINITY,
            Real::INFINITY,
            Real::NEG_INFINITY,
            Real::NEG_INFINITY,
        );
        for &(x, z) in &centres {
            x0 = x0.min(x - r);
            z0 = z0.min(z - r);
            x1 = x1.max(x + r);
            z1 = z1.max(z + r);
        }
        let (x0, z0) = (x0 - CELL, z0 - CELL);
        let nx = ((x1 - x0) / CELL).ceil() as usize + 2;
        let nz = ((z1 - z0) / CELL).ceil() as usize + 2;
        // No mug's handle spans a footprint this large; points that would
        // (a cloud that is no mug, or not in its frame) model no handle, and
        // the footprint's and the opening's cost stays bounded.
        if nx > MAX_FOOTPRINT_CELLS || nz > MAX_FOOTPRINT_CELLS {
            return None;
        }
        // Each cell keeps its VOTES deepest disk depths; the footprint's depth
        // is the last of them, so one noisy point cannot push the boundary.
        let votes = VOTES;
        let mut top: Vec<Real> = vec![-1.0; nx * nz * votes];
        let span = (r / CELL).ceil() as isize + 1;
        for &(cx, cz) in &centres {
            let (ci, ck) = (((cx - x0) / CELL) as isize, ((cz - z0) / CELL) as isize);
            for k in (ck - span).max(0)..=(ck + span).min(nz as isize - 1) {
                for i in (ci - span).max(0)..=(ci + span).min(nx as isize - 1) {
                    let (px, pz) = (x0 + (i as Real + 0.5) * CELL, z0 + (k as Real + 0.5) * CELL);
                    let mut d = r - (px - cx).hypot(pz - cz);
                    let at = (k as usize * nx + i as usize) * votes;
                    for slot in &mut top[at..at + votes] {
                        if d > *slot {
                            std::mem::swap(&mut d, slot);
                        }
                    }
                }
            }
        }
        let depth: Vec<Real> = top.chunks(votes).map(|c| c[votes - 1]).collect();
        let (nbx, nbz) = (nx.div_ceil(BLOCK), nz.div_ceil(BLOCK));
        let mut block_max = vec![-1.0; nbx * nbz];
        for k in 0..nz {
            for i in 0..nx {
                let b = &mut block_max[(k / BLOCK) * nbx + i / BLOCK];
                *b = Real::max(*b, depth[k * nx + i]);
            }
        }
        Some(HandleSlab {
            x0,
            z0,
            nx,
            nz,
            depth,
            block_max,
            nbx,
            half_width: rho + margin,
            y0,
            yaw,
        })
    }

    /// The frame the model was built in (the body axis refitted to the
    /// wall) as a pose in the given mug frame, and the model re-expressed in
    /// that frame ([`Self::to_local`] becomes the identity): a point's depth
    /// is unchanged, asked in the new frame.
    pub fn rebased(mut self) -> (Pose, CompletedMug) {
        let frame = self.to_local.inverse();
        self.to_local = Pose::IDENTITY;
        (frame, self)
    }

    /// Bounds `(min, max)` of the model in its refitted frame
    /// ([`Self::to_local`]).
    pub fn local_bounds(&self) -> (Vec3, Vec3) {
        (self.lo, self.hi)
    }

    /// The map from the given mug frame into the frame the model was built
    /// in: identity up to the refit of the body axis.
    pub fn to_local(&self) -> Pose {
        self.to_local
    }

    /// The handle slab's half-width (tube radius + margin), when a handle was seen.
    pub fn handle_half_width(&self) -> Option<Real> {
        self.handle.as_ref().map(|h| h.half_width)
    }

    /// Whether a handle was seen (and so is modelled).
    pub fn has_handle(&self) -> bool {
        self.handle.is_some()
    }

    /// Whether the cloud shows the handle: a modelled handle of at least
    /// [`HANDLE_SEEN_POINTS`] points (a few noisy body points standing out
    /// of the wall make a slab, not a seen handle). The answer tells the
    /// user when not: a view from behind the mug cannot be completed.
    pub fn handle_seen(&self) -> bool {
        self.handle.is_some() && self.handle_points >= HANDLE_SEEN_POINTS
    }

    /// How far the model is grown beyond the fitted surface (m): asking
    /// depth > tol + margin asks the model as fitted.
    pub fn margin(&self) -> Real {
        self.margin
    }

    /// Whether a hook's centreline (points in the given mug frame) threads
    /// the model's handle: crosses the loop's plane inside the opening the
    /// handle and the body enclose an odd number of times. `None` when the
    /// model has no closed opening to tell by (no handle seen, or a loop the
    /// fit left open).
    pub fn threaded_by(&self, centreline: impl IntoIterator<Item = Vec3>) -> Option<bool> {
        let o = self.opening.as_ref()?;
        let line = centreline.into_iter().map(|p| self.to_local.transform_point(p));
        Some(o.crossings(line) % 2 == 1)
    }

    /// For a hook's centreline (points in the given mug frame) that crosses
    /// the handle's plane within `reach` (m) of the opening: the shifts of
    /// the mug (given mug frame) that move the crossing to the nearest place
    /// where a rod has at least the opening's most room, then 1, 2 and 3 mm
    /// less ([`CENTRING_ROOM_STEPS`]; repeats left out), and the crossing's
    /// distance from the opening. Empty without a closed opening or such a
    /// crossing. A shift lies in the plane, so it moves every crossing of the
    /// line by the same amount: after it the line crosses there exactly.
    ///
    /// Most room first: the model's opening is a little smaller than the
    /// real one, so where the model has the most room the real mug does too;
    /// less room moves the mug less (a tall handle's opening is a slot, as
    /// wide along most of its height).
    pub fn centring_shifts(&self, centreline: impl IntoIterator<Item = Vec3>, reach: Real) -> Vec<Vec3> {
        let Some(o) = self.opening.as_ref() else {
            return Vec::new();
        };
        let line = centreline.into_iter().map(|p| self.to_local.transform_point(p));
        let Some((crossing, distance, _)) = o.crossing_nearest(line) else {
            return Vec::new();
        };
        if distance > reach {
            return Vec::new();
        }
        let mut shifts: Vec<Vec3> = Vec::new();
        for k in 0..CENTRING_ROOM_STEPS {
            let min_room = o.max_room() - k as Real * 0.001;
            if let Some(target) = o.nearest_with_room(crossing, min_room) {
                let shift = self.to_local.rotation.inverse() * (crossing - target);
                if !shifts.contains(&shift) {
                    shifts.push(shift);
                }
            }
        }
        shifts
    }

    /// Where a hook's centreline (given mug frame) crosses the plane the
    /// handle's loop lies in (y = 0 of the model's frame) on the handle's
    /// side (x > 0), as (x, z) in the model's frame, and its distance from
    /// the body's axis segment: of several crossings, the nearest. `None`
    /// when it crosses there nowhere. Asks nothing of the handle, so it
    /// speaks for a view that hid it (`gdc::agreement`).
    pub fn handle_plane_crossing(
        &self,
        centreline: impl IntoIterator<Item = Vec3>,
    ) -> Option<(Real, Real, Real)> {
        let (lo, hi) = (self.lo.z, self.hi.z);
        let from_axis = |x: Real, z: Real| x.hypot((lo - z).max(z - hi).max(0.0));
        let line = centreline.into_iter().map(|p| self.to_local.transform_point(p));
        let mut best: Option<(Real, Real, Real)> = None;
        for (c, _) in opening::plane_crossings(line, 0.0) {
            let d = from_axis(c.x, c.z);
            if c.x > 0.0 && best.is_none_or(|b| d < b.2) {
                best = Some((c.x, c.z, d));
            }
        }
        best
    }

    /// How far a hook's centreline (given mug frame) crosses the handle's
    /// plane from the opening (m, see [`Self::centring_shifts`]), and the
    /// centreline's unit direction there (given mug frame).
    pub fn crossing_near_opening(&self, centreline: impl IntoIterator<Item = Vec3>) -> Option<(Real, Vec3)> {
        let o = self.opening.as_ref()?;
        let line = centreline.into_iter().map(|p| self.to_local.transform_point(p));
        o.crossing_nearest(line)
            .map(|(_, d, dir)| (d, self.to_local.rotation.inverse() * dir))
    }

    /// How deep a mug-frame point lies inside the completed mug (m, ≤ 0 outside).
    pub fn depth(&self, p: Vec3) -> Real {
        self.depth_local(self.to_local.transform_point(p))
    }

    /// [`Self::depth`] of a point already in the model's frame ([`Self::to_local`]).
    pub fn depth_local(&self, p: Vec3) -> Real {
        let (body, handle) = self.depth_by_part_local(p);
        body.max(handle)
    }

    /// Whether a point within `r` of `c` (both in the model's frame) can lie
    /// deeper than `above` (≥ 0) inside the model. `false` only when none can:
    /// the bounds are conservative (triangle inequality, the widest slice and
    /// deepest footprint block the ball reaches, [`BOUND_SLACK`] for rounding),
    /// so skipping such a ball never changes a depth maximum above `above`.
    pub fn may_be_deeper(&self, c: Vec3, r: Real, above: Real) -> bool {
        let r = r + BOUND_SLACK;
        if c.cmplt(self.lo - Vec3::splat(r)).any() || c.cmpgt(self.hi + Vec3::splat(r)).any() {
            return false;
        }
        let floor = above - BOUND_SLACK;
        let (z_lo, z_hi) = (c.z - r, c.z + r);
        if z_hi + self.margin >= 0.0
            && z_lo <= self.height
            && self.widest_between(z_lo, z_hi) - (c.x.hypot(c.y) - r) > floor
        {
            return true;
        }
        self.handle.as_ref().is_some_and(|h| {
            h.half_width - (h.height_of(c).abs() - r) > floor
                && h.max_depth_in((c.x - r, c.x + r), (c.z - r, c.z + r)) > floor
        })
    }

    /// The widest body slice a point with height in `[z_lo, z_hi]` can lie
    /// in (the slices `depth_local` reads for those heights).
    fn widest_between(&self, z_lo: Real, z_hi: Real) -> Real {
        let bin = |z: Real| ((z.max(0.0) / BIN) as usize).min(self.radius.len() - 1);
        self.radius[bin(z_lo)..=bin(z_hi)]
            .iter()
            .fold(Real::NEG_INFINITY, |a, &b| a.max(b))
    }

    /// `depth_local(p) > tol` for `tol ≥ 0` (GDC's overlap test), the body
    /// and the handle tried in turn and their cheap bounds first: the same
    /// answer (tested), a square root less for most points.
    #[inline]
    pub fn deeper_than_local(&self, p: Vec3, tol: Real) -> bool {
        debug_assert!(tol >= 0.0, "deeper_than_local needs tol ≥ 0, got {tol}");
        // A cleared cell holds no point deeper than 0 ≤ tol.
        self.interior.may_hold(p) && self.deeper_than_local_exactly(p, tol)
    }

    /// [`Self::deeper_than_local`] without the grid.
    fn deeper_than_local_exactly(&self, p: Vec3, tol: Real) -> bool {
        if p.cmplt(self.lo).any() || p.cmpgt(self.hi).any() {
            return false;
        }
        let z = p.z + self.margin;
        let body = z >= 0.0 && p.z <= self.height && z > tol && self.height - p.z > tol && {
            let bin = ((p.z.max(0.0) / BIN) as usize).min(self.radius.len() - 1);
            exceeds_by_hypot(self.radius[bin], p.x, p.y, tol)
        };
        body || self.handle.as_ref().is_some_and(|h| h.deeper_than(p, tol))
    }

    /// [`Self::depth_local`] in the body and in the handle, apart.
    fn depth_by_part_local(&self, p: Vec3) -> (Real, Real) {
        if p.cmplt(self.lo).any() || p.cmpgt(self.hi).any() {
            return (-1.0, -1.0);
        }
        let z = p.z + self.margin;
        let body = if z < 0.0 || p.z > self.height {
            -1.0
        } else {
            let bin = ((p.z.max(0.0) / BIN) as usize).min(self.radius.len() - 1);
            (self.radius[bin] - p.x.hypot(p.y)).min(z).min(self.height - p.z)
        };
        (body, self.handle.as_ref().map_or(-1.0, |h| h.depth_at(p)))
    }

    /// Samples of the completed mug's outer layer (within `layer` m of its
    /// surface) on a grid of `cell` m (in the model's frame), returned in the
    /// given mug frame: C_GDC's volume samples.
    pub fn layer_samples(&self, cell: Real, layer: Real) -> Vec<Vec3> {
        let n = ((self.hi - self.lo) / cell).ceil();
        let mut out = Vec::new();
        for k in 0..n.z as usize {
            for j in 0..n.y as usize {
                for i in 0..n.x as usize {
                    let p = self.lo + (Vec3::new(i as Real, j as Real, k as Real) + 0.5) * cell;
                    let d = self.depth_local(p);
                    if d > 0.0 && d <= layer {
                        out.push(self.to_local.inverse_transform_point(p));
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn a_full_cloud_of_a_mug_completes_to_a_model_that_contains_its_surface_and_keeps_the_opening() {
        let mug = crate::scene::library::generate_mug(2024, crate::scene::mug::MugSplit::Train, 0).unwrap();
        let cloud = mug.sample_cloud(2000, &mut ChaCha8Rng::seed_from_u64(1));
        let m = CompletedMug::from_cloud(&cloud, 0.001).unwrap();
        assert!(m.has_handle(), "{} handle points", m.handle_points);
        // The surface lies inside, or within a millimetre of, the model.
        let surface = mug.sample_cloud(3000, &mut ChaCha8Rng::seed_from_u64(2));
        let outside = surface.iter().filter(|p| m.depth(**p) < -0.001).count();
        assert!(
            outside < 30,
            "{outside} of 3000 surface points lie outside the model"
        );
        // The opening's centre is free.
        let c = mug.opening_centre().unwrap();
        assert!(m.depth(c) < 0.0, "opening centre at depth {}", m.depth(c));
        // Far points are outside; the body's axis is inside.
        assert!(m.depth(Vec3::new(0.3, 0.0, 0.05)) < 0.0);
        assert!(m.depth(Vec3::new(0.0, 0.0, 0.05)) > 0.01);
    }

    /// A training mug's 2 000-point cloud in a frame whose origin is `shift`
    /// off the mug's axis: (mug, shift, cloud).
    fn cloud_off_the_axis() -> (crate::scene::Mug, Vec3, Vec<Vec3>) {
        let mug = crate::scene::library::generate_mug(2024, crate::scene::mug::MugSplit::Train, 3).unwrap();
        let shift = Vec3::new(0.004, -0.003, 0.0);
        let cloud: Vec<Vec3> = mug
            .sample_cloud(2000, &mut ChaCha8Rng::seed_from_u64(5))
            .into_iter()
            .map(|p| p - shift)
            .collect();
        (mug, shift, cloud)
    }

    #[test]
    fn a_frame_off_the_axis_is_refitted_onto_it_and_an_exact_one_can_be_trusted() {
        let (_, shift, cloud) = cloud_off_the_axis();
        let refit = CompletedMug::from_cloud(&cloud, 0.0).unwrap();
        // The model's frame sits on the true axis: a given-frame point p is
        // the true p + shift, so the given origin maps to +shift.
        let moved = refit.to_local().transform_point(Vec3::ZERO);
        let off = Vec3::new(moved.x - shift.x, moved.y - shift.y, 0.0).length();
        assert!(off < 0.0015, "refitted origin {moved}, expected {shift}");
        let trusted = CompletedMug::from_cloud_in_given_frame(&cloud, 0.0).unwrap();
        assert_eq!(trusted.to_local(), Pose::IDENTITY);
    }

    /// The handle's direction (°, about +z) the completed model of a
    /// training mug's cloud uses, the cloud seen from the side `keep` accepts
    /// and given in a frame turned by `turn_deg` about the body axis.
    fn handle_direction_used(keep: fn(&Vec3) -> bool, turn_deg: Real) -> Real {
        let mug = crate::scene::library::generate_mug(2024, crate::scene::mug::MugSplit::Train, 3).unwrap();
        let turn = crate::geometry::Rot::from_rotation_z(turn_deg.to_radians());
        let cloud: Vec<Vec3> = mug
            .sample_cloud(3000, &mut ChaCha8Rng::seed_from_u64(8))
            .into_iter()
            .filter(keep)
            .map(|p| turn.inverse() * p)
            .collect();
        let m = CompletedMug::from_cloud(&cloud, 0.001).unwrap();
        assert!(m.handle_seen());
        let x = m.to_local().inverse().rotation * Vec3::X;
        x.y.atan2(x.x).to_degrees()
    }

    /// A frame whose handle direction is off (an estimated pose, a user's
    /// tracker) is turned onto the handle's plane — from a view of one side,
    /// which shows one face of the tube, as from the whole surface — and an
    /// exact frame stays as it is.
    #[test]
    fn a_frame_turned_about_the_axis_is_turned_back_onto_the_handle() {
        let whole: fn(&Vec3) -> bool = |_| true;
        let one_side: fn(&Vec3) -> bool = |p| p.y > -0.002;
        for (keep, side) in [(whole, "whole surface"), (one_side, "one side")] {
            for turn in [-5.0, -2.5, 0.0, 2.5, 5.0] {
                let used = handle_direction_used(keep, turn);
                assert!(
                    (used + turn).abs() < 1.5,
                    "{side}, frame turned {turn}°: the model's handle points {used:.2}° from the frame's +x, the handle {:.2}°",
                    -turn
                );
            }
        }
    }

    /// Points standing out of the body far beyond any handle (a cloud that
    /// is not one mug) model no handle: the footprint's cost is bounded.
    #[test]
    fn a_handle_footprint_larger_than_any_mug_models_no_handle() {
        let mug = crate::scene::library::generate_mug(2024, crate::scene::mug::MugSplit::Train, 0).unwrap();
        let mut cloud = mug.sample_cloud(2000, &mut ChaCha8Rng::seed_from_u64(1));
        assert!(CompletedMug::from_cloud(&cloud, 0.001).unwrap().has_handle());
        for i in 0..400 {
            for dz in [0.0, 0.002] {
                cloud.push(Vec3::new(
                    0.08 + 0.001 * i as Real,
                    0.001 * (i % 3) as Real,
                    0.05 + dz,
                ));
            }
        }
        let m = CompletedMug::from_cloud(&cloud, 0.001).unwrap();
        assert!(!m.has_handle(), "a 40 cm strip was modelled as a handle");
    }

    #[test]
    fn a_rebased_model_gives_each_point_the_depth_it_had() {
        let (mug, shift, cloud) = cloud_off_the_axis();
        let m = CompletedMug::from_cloud(&cloud, 0.001).unwrap();
        assert_ne!(
            m.to_local(),
            Pose::IDENTITY,
            "the frame is off the axis: refitted"
        );
        let (frame, rebased) = m.clone().rebased();
        assert_eq!(rebased.to_local(), Pose::IDENTITY);
        let probe = mug.sample_cloud(500, &mut ChaCha8Rng::seed_from_u64(6));
        for p in probe.iter().map(|p| *p - shift + Vec3::new(0.0, 0.0, 0.002)) {
            let (before, after) = (m.depth(p), rebased.depth(frame.inverse_transform_point(p)));
            assert!((before - after).abs() < 1e-5, "{p}: {before} vs {after}");
        }
    }

    /// The overlap test's shortcut answers as the depth does, for points in
    /// and around a one-view model (body, handle, opening, outside) and at
    /// the tolerances GDC uses.
    #[test]
    fn deeper_than_answers_as_the_depth_does() {
        use rand::RngExt;
        let (_, _, cloud) = cloud_off_the_axis();
        let m = CompletedMug::from_cloud(&cloud, 0.001).unwrap();
        assert!(m.has_handle());
        let (lo, hi) = m.local_bounds();
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let (mut inside, mut handle) = (0, 0);
        for n in 0..200_000 {
            let p = Vec3::new(
                rng.random_range(lo.x - 0.005..hi.x + 0.005),
                rng.random_range(lo.y - 0.005..hi.y + 0.005),
                rng.random_range(lo.z - 0.005..hi.z + 0.005),
            );
            let tol = [0.0, 0.0005, 0.002][n % 3];
            let depth = m.depth_local(p);
            assert_eq!(
                m.deeper_than_local(p, tol),
                depth > tol,
                "{p} at tol {tol}: depth {depth}"
            );
            inside += usize::from(depth > tol);
            handle += usize::from(m.depth_by_part_local(p).1 > tol);
        }
        assert!(
            inside > 5_000 && handle > 500,
            "{inside} inside, {handle} in the handle"
        );
    }

    /// The square root skipped away from the boundary changes no answer: on
    /// 10⁶ cases, a tenth of them within a few ulps of it, a third within
    /// the band, and the rest anywhere.
    #[test]
    fn exceeds_by_hypot_answers_as_the_square_root_does() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut near = 0;
        for n in 0..1_000_000 {
            let r: Real = rng.random_range(0.0..0.08);
            let tol = [0.0, 0.0005, 0.001, 0.003][n % 4];
            let angle: Real = rng.random_range(0.0..std::f32::consts::TAU);
            let h = match n % 10 {
                0 => {
                    // Within a few ulps of r − tol.
                    let t = (r - tol).max(0.0);
                    let ulps: i32 = rng.random_range(-4..=4);
                    Real::from_bits((t.to_bits() as i32 + ulps).max(0) as u32)
                }
                1..=3 => (r - tol) + rng.random_range(-2.0 * HYPOT_BAND..2.0 * HYPOT_BAND),
                _ => rng.random_range(0.0..0.1),
            };
            let (a, b) = (h * angle.cos(), h * angle.sin());
            near += usize::from(((r - tol) - a.hypot(b)).abs() < HYPOT_BAND);
            assert_eq!(
                exceeds_by_hypot(r, a, b, tol),
                r - a.hypot(b) > tol,
                "r {r} a {a} b {b} tol {tol}"
            );
        }
        assert!(near > 100_000, "{near} cases near the boundary");
    }

    #[test]
    fn the_quantile_is_the_sorted_element() {
        use rand::RngExt;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for n in 1..60 {
            // Few distinct values: ties, and −0 beside +0.
            let v: Vec<Real> = (0..n)
                .map(|_| [-0.0, 0.0, 1.0, -2.5, 3.0][rng.random_range(0..5)] * rng.random_range(1..3) as Real)
                .collect();
            let mut sorted = v.clone();
            sorted.sort_by(Real::total_cmp);
            for q in [0.0, 0.5, 0.9, 0.95, 0.99, 1.0] {
                let want = sorted[((n - 1) as Real * q).round() as usize];
                let got = quantile(&mut v.clone(), q).unwrap();
                assert_eq!(got.to_bits(), want.to_bits(), "n {n}, q {q}");
            }
        }
        assert_eq!(quantile(&mut [], 0.5), None);
    }

    #[test]
    fn a_sparse_cloud_of_the_whole_surface_keeps_its_points() {
        // 1024 points over a whole mug lie about 7 mm apart: not flying pixels.
        let mug = crate::scene::library::generate_mug(2024, crate::scene::mug::MugSplit::Train, 1).unwrap();
        let cloud = mug.sample_cloud(1024, &mut ChaCha8Rng::seed_from_u64(3));
        let kept = supported(&cloud).iter().filter(|k| **k).count();
        assert!(kept * 100 >= cloud.len() * 95, "{kept} of {} kept", cloud.len());
        let m = CompletedMug::from_cloud(&cloud, 0.0).unwrap();
        assert!(m.has_handle());
    }

    /// A tube of radius `r` about the z-axis segment through the origin
    /// (footprint: the strip |x| ≤ r of 1 mm cells).
    fn straight_tube(r: Real) -> HandleSlab {
        let (nx, nz): (usize, usize) = (40, 40);
        let (x0, z0) = (-0.02, -0.02);
        let depth: Vec<Real> = (0..nz)
            .flat_map(|_| (0..nx).map(move |i| r - (x0 + (i as Real + 0.5) * CELL).abs()))
            .collect();
        let (nbx, nbz) = (nx.div_ceil(BLOCK), nz.div_ceil(BLOCK));
        HandleSlab {
            x0,
            z0,
            nx,
            nz,
            depth,
            block_max: vec![r; nbx * nbz],
            nbx,
            half_width: r,
            y0: 0.0,
            yaw: 0.0,
        }
    }

    #[test]
    fn the_handle_tube_is_round_not_square() {
        let r = 0.004;
        let tube = straight_tube(r);
        // On the axis and on its faces the slab and the tube agree.
        let on_axis = tube.depth_at(Vec3::new(0.0005, 0.0, 0.0));
        assert!((on_axis - (r - 0.0005)).abs() < 1e-6, "{on_axis}");
        assert!(tube.depth_at(Vec3::new(0.0005, r + 1e-4, 0.0)) < 0.0);
        // 2.5 mm across and 2.5 mm up: inside by r − 2.5 mm · √2.
        let d = tube.depth_at(Vec3::new(0.0025, 0.0025, 0.0));
        assert!((d - (r - 0.0025 * std::f32::consts::SQRT_2)).abs() < 1e-6, "{d}");
        // The square slab's corner, 3.5 mm across and 3 mm up, is outside the round tube.
        assert!(tube.depth_at(Vec3::new(0.0035, 0.003, 0.0)) < 0.0);
        // Never deeper than the slab or the footprint (what the chunk bounds assume).
        for (x, y) in [
            (0.0005, 0.001),
            (0.0015, 0.0035),
            (0.0035, 0.0002),
            (0.0025, 0.0025),
        ] {
            let p = Vec3::new(x, y, 0.0);
            let centre = tube.x0 + (((x - tube.x0) / CELL).floor() + 0.5) * CELL;
            let f = r - centre.abs();
            assert!(tube.depth_at(p) <= f.min(r - y) + 1e-7, "{p}");
        }
    }

    #[test]
    fn a_centreline_point_off_the_loop_is_pulled_back_by_its_neighbours() {
        // Points of a straight stretch of tube along x, their centres 4 mm
        // above (z); one centre was placed 8 mm off (the far side of the tube).
        let proj: Vec<(Real, Real)> = (0..30).map(|i| (i as Real * 0.001, 0.0)).collect();
        let mut centres: Vec<(Real, Real)> = proj.iter().map(|&(x, _)| (x, 0.004)).collect();
        centres[15].1 = -0.004;
        let smoothed = smooth_along_the_loop(&neighbourhoods(&proj, 0.010), &centres);
        for (i, (c, s)) in centres.iter().zip(&smoothed).enumerate() {
            assert!((s.0 - c.0).abs() < 1e-6, "point {i} moved along the loop: {s:?}");
            assert!((s.1 - 0.004).abs() < 1e-6, "point {i}'s centre at {s:?}");
        }
    }

    #[test]
    fn an_isolated_point_is_not_part_of_the_model() {
        let mut pts: Vec<Vec3> = (0..40)
            .flat_map(|i| {
                (0..8).map(move |k| {
                    let a = i as Real * 0.1;
                    Vec3::new(0.04 * a.cos(), 0.04 * a.sin(), 0.004 * k as Real)
                })
            })
            .collect();
        pts.push(Vec3::new(0.07, 0.0, 0.02));
        let kept = supported(&pts);
        assert!(!kept[pts.len() - 1], "the flying pixel is dropped");
        assert!(kept[..pts.len() - 1].iter().all(|k| *k));
    }
}
