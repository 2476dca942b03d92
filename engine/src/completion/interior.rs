//! Which cells of a grid over the completed mug's box may hold a point of
//! the model's interior (depth > 0): one bit lookup that clears most rack
//! samples before GDC's exact point test ([`CompletedMug::deeper_than_local`]).
//!
//! Why: a free proposal's overlap test must clear every rack sample near the
//! mug (≈ 5 000 for a hung mug), and the exact test — body slice, handle slab,
//! footprint cell, each with its branches — was half of an unknown mug's GDC
//! time (perf). Most of those samples lie millimetres outside the model,
//! where a cell's bound already answers.
//!
//! The bounds are separable: a cell may hold a body point only if its height
//! range reaches a slice whose radius exceeds the distance from the axis to
//! the cell's xy-rectangle, and a handle point only if its y-range meets the
//! slab and its xz-rectangle a footprint cell of positive depth. Each cell is
//! widened by [`BOUND_SLACK`] on every side and compared against
//! −[`BOUND_SLACK`], so f32 rounding — of the cell index a point is given,
//! of the slice radius and of the distances — never clears a cell that holds
//! an interior point (tested on points at the surface).

use super::{BOUND_SLACK, CELL, CompletedMug, HandleSlab};
use crate::geometry::{Real, Vec3};

/// Edge of a grid cell (m): fine enough that a sample a few millimetres
/// outside the mug falls in a cleared cell, coarse enough that building
/// the grid costs a small part of the completion.
pub(crate) const INTERIOR_CELL: Real = 0.002;

/// Most cells along an axis: a model of any size (a cloud scattered through
/// the workspace completes to a huge one) builds its grid in bounded time,
/// with coarser cells.
const MAX_CELLS_PER_AXIS: Real = 96.0;

/// The grid: a bit per cell, set when the cell may hold an interior point.
#[derive(Debug, Clone)]
pub(crate) struct InteriorCells {
    origin: Vec3,
    inv_cell: Real,
    dims: [usize; 3],
    bits: Vec<u64>,
}

impl InteriorCells {
    /// A grid that clears nothing: every point gets the exact test.
    pub(crate) fn none() -> InteriorCells {
        InteriorCells {
            origin: Vec3::ZERO,
            inv_cell: 1.0,
            dims: [0; 3],
            bits: Vec::new(),
        }
    }

    /// The grid of `mug` (its box and one cell beyond on every side).
    pub(crate) fn new(mug: &CompletedMug) -> InteriorCells {
        let extent = mug.hi - mug.lo;
        let c = INTERIOR_CELL.max(extent.max_element() / MAX_CELLS_PER_AXIS);
        if !(c.is_finite() && extent.min_element() >= 0.0) {
            return Self::none();
        }
        let origin = mug.lo - Vec3::splat(c);
        let dim = |e: Real| ((e / c).ceil() as usize).min(MAX_CELLS_PER_AXIS as usize + 1) + 2;
        let dims = [dim(extent.x), dim(extent.y), dim(extent.z)];
        // Cell i spans [origin + i·c, origin + (i + 1)·c], widened by the slack.
        let span = |o: Real, i: usize| {
            (
                o + i as Real * c - BOUND_SLACK,
                o + (i + 1) as Real * c + BOUND_SLACK,
            )
        };
        let floor = -BOUND_SLACK;
        // Per height layer: can it hold body points, and the widest slice it reaches.
        let widest: Vec<Option<Real>> = (0..dims[2])
            .map(|k| {
                let (z0, z1) = span(origin.z, k);
                (z1 + mug.margin > floor && mug.height - z0 > floor).then(|| mug.widest_between(z0, z1))
            })
            .collect();
        // Per xy column: the distance from the axis to its rectangle.
        let nearest: Vec<Real> = (0..dims[1])
            .flat_map(|j| {
                let (y0, y1) = span(origin.y, j);
                (0..dims[0]).map(move |i| {
                    let (x0, x1) = span(origin.x, i);
                    Real::clamp(0.0, x0, x1).hypot(Real::clamp(0.0, y0, y1))
                })
            })
            .collect();
        let handle = mug
            .handle
            .as_ref()
            .map(|h| HandleBounds::new(h, origin, dims, &span));
        let mut bits = vec![0u64; (dims[0] * dims[1] * dims[2]).div_ceil(64)];
        for (k, widest) in widest.iter().enumerate() {
            for j in 0..dims[1] {
                // This row's footprint bounds, where the row meets the slab.
                let tube_row = handle
                    .as_ref()
                    .filter(|h| h.slab[j])
                    .map(|h| &h.footprint[k * dims[0]..(k + 1) * dims[0]]);
                for i in 0..dims[0] {
                    let body = widest.is_some_and(|w| w - nearest[j * dims[0] + i] > floor);
                    let tube = tube_row.is_some_and(|f| f[i] > floor);
                    if body || tube {
                        let idx = (k * dims[1] + j) * dims[0] + i;
                        bits[idx / 64] |= 1 << (idx % 64);
                    }
                }
            }
        }
        InteriorCells {
            origin,
            inv_cell: 1.0 / c,
            dims,
            bits,
        }
    }

    /// `false` only when no point of `p`'s cell lies inside the model
    /// (depth > 0); a point off the grid (or not finite) gets `true`, and so
    /// the exact test.
    #[inline]
    pub(crate) fn may_hold(&self, p: Vec3) -> bool {
        let f = (p - self.origin) * self.inv_cell;
        if !(f.x >= 0.0 && f.y >= 0.0 && f.z >= 0.0) {
            return true;
        }
        let (i, j, k) = (f.x as usize, f.y as usize, f.z as usize);
        let [nx, ny, nz] = self.dims;
        if i >= nx || j >= ny || k >= nz {
            return true;
        }
        let idx = (k * ny + j) * nx + i;
        self.bits[idx / 64] >> (idx % 64) & 1 == 1
    }

    /// Cells of the grid, and how many may hold an interior point.
    #[cfg(test)]
    pub(crate) fn occupancy(&self) -> (usize, usize) {
        let n = self.dims.iter().product();
        let set = self.bits.iter().map(|w| w.count_ones() as usize).sum();
        (n, set)
    }
}

/// The handle's separable bounds on the grid.
struct HandleBounds {
    /// Per y layer: does its range meet the slab |y − y0| < half-width?
    slab: Vec<bool>,
    /// Per xz column (row-major in x): the deepest footprint cell its
    /// rectangle can fall in (−1 off the footprint).
    footprint: Vec<Real>,
}

impl HandleBounds {
    fn new(
        h: &HandleSlab,
        origin: Vec3,
        dims: [usize; 3],
        span: &dyn Fn(Real, usize) -> (Real, Real),
    ) -> HandleBounds {
        let slab = (0..dims[1])
            .map(|j| {
                let (y0, y1) = span(origin.y, j);
                let (a, b) = (
                    h.height_of(Vec3::new(0.0, y0, 0.0)),
                    h.height_of(Vec3::new(0.0, y1, 0.0)),
                );
                let nearest = if a <= 0.0 && b >= 0.0 {
                    0.0
                } else {
                    a.abs().min(b.abs())
                };
                h.half_width - nearest > -BOUND_SLACK
            })
            .collect();
        // The footprint cells a coordinate range can be given, as
        // `deeper_than` computes them (truncation; negative is off the grid).
        let cells = |lo: Real, hi: Real, o: Real, n: usize| -> Option<(usize, usize)> {
            let (a, b) = ((lo - o) / CELL, (hi - o) / CELL);
            if b < 0.0 || a >= n as Real {
                return None;
            }
            Some(((a.max(0.0) as usize).min(n - 1), (b.max(0.0) as usize).min(n - 1)))
        };
        let mut footprint = vec![-1.0; dims[0] * dims[2]];
        for k in 0..dims[2] {
            let (z0, z1) = span(origin.z, k);
            let Some((k0, k1)) = cells(z0, z1, h.z0, h.nz) else {
                continue;
            };
            for i in 0..dims[0] {
                let (x0, x1) = span(origin.x, i);
                let Some((i0, i1)) = cells(x0, x1, h.x0, h.nx) else {
                    continue;
                };
                let mut deepest: Real = -1.0;
                for kk in k0..=k1 {
                    for &d in &h.depth[kk * h.nx + i0..=kk * h.nx + i1] {
                        deepest = deepest.max(d);
                    }
                }
                footprint[k * dims[0] + i] = deepest;
            }
        }
        HandleBounds { slab, footprint }
    }
}

#[cfg(test)]
mod tests {
    use super::super::BIN;
    use super::*;
    use crate::scene::library::generate_mug;
    use crate::scene::mug::MugSplit;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Completed models of a few generated mugs: from a whole cloud and from one view.
    fn models() -> Vec<CompletedMug> {
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        let mut out = Vec::new();
        for i in 0..4 {
            let mug = generate_mug(2024, MugSplit::Train, i).unwrap();
            let whole = mug.sample_cloud(1500, &mut rng);
            out.push(CompletedMug::from_cloud(&whole, 0.001).unwrap());
            let eye = crate::scene::sensor::random_eye(mug.rays.centre(), (0.4, 1.0), &mut rng);
            let view = mug.rays.view_points(eye, 1024, &mut rng).unwrap();
            out.push(CompletedMug::from_cloud(&view, 0.0).unwrap());
        }
        assert!(out.iter().filter(|m| m.has_handle()).count() >= 6);
        out
    }

    /// A point a few ulps from `v`, either side.
    fn ulps_off(v: Real, rng: &mut ChaCha8Rng) -> Real {
        let bits = v.to_bits() as i64 + rng.random_range(-4..=4i64);
        Real::from_bits(bits.max(0) as u32)
    }

    /// The grid never clears a cell that holds a point deeper than 0, on
    /// points anywhere about each model, on points at the body's surface and
    /// on points at the grid's own cell walls (each a few ulps either side);
    /// and it does clear a good part of the box.
    #[test]
    fn a_cleared_cell_holds_no_interior_point() {
        let mut rng = ChaCha8Rng::seed_from_u64(29);
        let (mut interior, mut cleared) = (0usize, 0usize);
        for m in models() {
            let g = &m.interior;
            let (lo, hi) = (m.lo - Vec3::splat(0.005), m.hi + Vec3::splat(0.005));
            let c = 1.0 / g.inv_cell;
            for n in 0..150_000 {
                let mut p = Vec3::new(
                    rng.random_range(lo.x..hi.x),
                    rng.random_range(lo.y..hi.y),
                    rng.random_range(lo.z..hi.z),
                );
                match n % 3 {
                    // On a cell wall of the grid, along one axis.
                    1 => {
                        let axis = n % 9 / 3;
                        let cell = ((p[axis] - g.origin[axis]) / c).round();
                        p[axis] = ulps_off(g.origin[axis] + cell * c, &mut rng);
                    }
                    // At the body's surface at this height.
                    2 if p.z >= 0.0 && p.z <= m.height => {
                        let bin = ((p.z / BIN) as usize).min(m.radius.len() - 1);
                        let xy = Vec3::new(p.x, p.y, 0.0).normalize_or(Vec3::X) * m.radius[bin];
                        p = Vec3::new(ulps_off(xy.x, &mut rng), ulps_off(xy.y, &mut rng), p.z);
                    }
                    _ => {}
                }
                let deep = m.depth_local(p) > 0.0;
                assert!(
                    !deep || g.may_hold(p),
                    "{p}: depth {} in a cleared cell",
                    m.depth_local(p)
                );
                interior += usize::from(deep);
                cleared += usize::from(!g.may_hold(p));
            }
            let (cells, set) = g.occupancy();
            // The body fills much of its own box; the rest (the handle's side,
            // the corners, the opening above the rim) is cleared.
            assert!(
                set * 4 < cells * 3,
                "{set} of {cells} cells may hold an interior point"
            );
        }
        assert!(
            interior > 50_000 && cleared > 300_000,
            "{interior} interior, {cleared} cleared"
        );
    }

    /// GDC's overlap test answers as the depth does with the grid in front
    /// (points about a model, at the tolerances GDC uses), and a model that
    /// is huge or degenerate still builds a grid of bounded size.
    #[test]
    fn the_grid_changes_no_answer_and_stays_small() {
        let mut rng = ChaCha8Rng::seed_from_u64(31);
        for m in models() {
            let (lo, hi) = (m.lo - Vec3::splat(0.003), m.hi + Vec3::splat(0.003));
            for n in 0..60_000 {
                let p = Vec3::new(
                    rng.random_range(lo.x..hi.x),
                    rng.random_range(lo.y..hi.y),
                    rng.random_range(lo.z..hi.z),
                );
                let tol = [0.0, 0.0005, 0.002][n % 3];
                assert_eq!(
                    m.deeper_than_local(p, tol),
                    m.depth_local(p) > tol,
                    "{p} at {tol}"
                );
            }
        }
        let mut big = models().remove(0);
        big.hi = Vec3::splat(50.0);
        big.lo = Vec3::splat(-50.0);
        let g = InteriorCells::new(&big);
        assert!(g.occupancy().0 <= (MAX_CELLS_PER_AXIS as usize + 3).pow(3));
        big.hi = Vec3::splat(Real::NAN);
        assert_eq!(InteriorCells::new(&big).occupancy().0, 0);
    }
}
