//! The opening of the completed mug's handle: the part of the loop's plane
//! that the handle and the body enclose, where a hook must cross it to hang
//! the mug ([`CompletedMug::threaded_by`]).
//!
//! Why: GDC's ranking, C_GDC, scores how much of the rack the mug covers as
//! it falls, not whether the hook passes through the handle. With an exact
//! mesh the two agree; with a completed model whose opening is a little
//! smaller than the real one (its margin, its fit), a candidate that GDC
//! pushed off the hook to clear the model can score as high as one still
//! threaded, and a hook under a thick rim scores higher than one through a
//! handle the model did not see. The threading test lets the ranking prefer
//! candidates that thread the model's own handle (`gdc::rank`).
//!
//! How: the handle's footprint grid, in the loop's plane y = y0, with a cell
//! blocked where the model (handle or body, margin included) holds its
//! centre; free cells reached from the grid's border by a 4-connected flood
//! are outside, the other free cells are the opening. A loop the fit left
//! open (a gap between the tube and the wall) encloses nothing, and then the
//! model cannot say whether a hook threads it (`None`).

use super::{CELL, CompletedMug};
use crate::geometry::{Real, Vec3, grid_neighbours4};

/// The enclosed cells of the handle's plane.
#[derive(Debug, Clone)]
pub(crate) struct Opening {
    x0: Real,
    z0: Real,
    nx: usize,
    nz: usize,
    y0: Real,
    /// Row-major (`nx` a row): whether the cell is enclosed and free.
    inside: Vec<bool>,
    /// The enclosed cells (row-major indices, ascending).
    enclosed: Vec<usize>,
    /// Per cell (row-major, 0 outside the opening): the room a rod centred
    /// there has, to the model's nearest material (m).
    room: Vec<Real>,
    /// The largest of `room`.
    max_room: Real,
}

impl Opening {
    /// The opening of `mug`'s handle, `None` when it has no handle or its
    /// loop encloses no cell.
    pub(crate) fn of(mug: &CompletedMug) -> Option<Opening> {
        let h = mug.handle.as_ref()?;
        let (x0, z0, nx, nz, y0) = (h.x0, h.z0, h.nx, h.nz, h.y0);
        let free: Vec<bool> = (0..nz)
            .flat_map(|k| (0..nx).map(move |i| (i, k)))
            .map(|(i, k)| {
                let p = Vec3::new(x0 + (i as Real + 0.5) * CELL, y0, z0 + (k as Real + 0.5) * CELL);
                mug.depth_local(p) <= 0.0
            })
            .collect();
        // Flood the outside from every free border cell.
        let mut outside = vec![false; nx * nz];
        let mut stack: Vec<usize> = (0..nx * nz)
            .filter(|&c| {
                let (i, k) = (c % nx, c / nx);
                free[c] && (i == 0 || k == 0 || i + 1 == nx || k + 1 == nz)
            })
            .collect();
        for &c in &stack {
            outside[c] = true;
        }
        while let Some(c) = stack.pop() {
            for n in grid_neighbours4(c, nx, nz) {
                if free[n] && !outside[n] {
                    outside[n] = true;
                    stack.push(n);
                }
            }
        }
        let inside: Vec<bool> = free.iter().zip(&outside).map(|(f, o)| *f && !o).collect();
        let room = room_of_cells(&inside, &free, nx, nz);
        let max_room = room.iter().copied().fold(0.0, Real::max);
        let enclosed: Vec<usize> = (0..nx * nz).filter(|&c| inside[c]).collect();
        (!enclosed.is_empty()).then_some(Opening {
            x0,
            z0,
            nx,
            nz,
            y0,
            inside,
            enclosed,
            room,
            max_room,
        })
    }

    /// The most room (m) a rod through the opening has anywhere in it.
    pub(crate) fn max_room(&self) -> Real {
        self.max_room
    }

    fn cell_centre(&self, c: usize) -> Vec3 {
        Vec3::new(
            self.x0 + ((c % self.nx) as Real + 0.5) * CELL,
            self.y0,
            self.z0 + ((c / self.nx) as Real + 0.5) * CELL,
        )
    }

    /// The enclosed cell nearest `q` (a point of the loop's plane) that
    /// satisfies `keep`, and its distance from `q` (the first such cell in
    /// row-major order on a tie).
    fn nearest_cell(&self, q: Vec3, keep: impl Fn(usize) -> bool) -> Option<(usize, Real)> {
        let mut best: Option<(usize, Real)> = None;
        for c in self.enclosed.iter().copied().filter(|&c| keep(c)) {
            let d = q.distance_squared(self.cell_centre(c));
            if best.is_none_or(|(_, b)| d < b) {
                best = Some((c, d));
            }
        }
        best.map(|(c, d)| (c, d.sqrt()))
    }

    /// Where the polyline (model frame) crosses the loop's plane nearest the
    /// opening, that crossing's distance from it (m, to the centre of the
    /// nearest enclosed cell), and the polyline's unit direction there;
    /// `None` when it does not cross the plane.
    pub(crate) fn crossing_nearest(
        &self,
        line: impl IntoIterator<Item = Vec3>,
    ) -> Option<(Vec3, Real, Vec3)> {
        let mut best: Option<(Vec3, Real, Vec3)> = None;
        for (q, segment) in plane_crossings(line, self.y0) {
            let q = Vec3::new(q.x, self.y0, q.z);
            if let Some((_, d)) = self.nearest_cell(q, |_| true)
                && best.is_none_or(|(_, b, _)| d < b)
            {
                best = Some((q, d, segment.normalize()));
            }
        }
        best
    }

    /// The centre of the enclosed cell nearest `q` (a point of the loop's
    /// plane) where a rod has at least `min_room` (m) of room.
    pub(crate) fn nearest_with_room(&self, q: Vec3, min_room: Real) -> Option<Vec3> {
        self.nearest_cell(q, |c| self.room[c] >= min_room)
            .map(|(c, _)| self.cell_centre(c))
    }

    /// Whether the point `(x, z)` of the loop's plane lies in the opening.
    fn contains(&self, x: Real, z: Real) -> bool {
        let (fi, fk) = ((x - self.x0) / CELL, (z - self.z0) / CELL);
        if !(fi >= 0.0 && fk >= 0.0) {
            return false;
        }
        let (i, k) = (fi as usize, fk as usize);
        i < self.nx && k < self.nz && self.inside[k * self.nx + i]
    }

    /// How many times the polyline (model frame) crosses the loop's plane
    /// inside the opening.
    pub(crate) fn crossings(&self, line: impl IntoIterator<Item = Vec3>) -> usize {
        plane_crossings(line, self.y0)
            .filter(|(q, _)| self.contains(q.x, q.z))
            .count()
    }
}

/// Where the polyline crosses the plane y = `y0`: per segment that crosses
/// it, the crossing point (on the plane up to rounding) and the segment's
/// vector.
pub(crate) fn plane_crossings(
    line: impl IntoIterator<Item = Vec3>,
    y0: Real,
) -> impl Iterator<Item = (Vec3, Vec3)> {
    let mut prev: Option<Vec3> = None;
    line.into_iter().filter_map(move |b| {
        let a = prev.replace(b)?;
        let (da, db) = (a.y - y0, b.y - y0);
        ((da > 0.0) != (db > 0.0) && da != db).then(|| (a + (b - a) * (da / (da - db)), b - a))
    })
}

/// Per cell (row-major): for an enclosed cell, the distance (m) from its
/// centre to the near side of the nearest blocked cell; 0 elsewhere. Only
/// blocked cells touching the opening (8-neighbours of an enclosed cell) are
/// asked: the loop that encloses it is where a rod through it meets
/// material first. The nearest is found by an exact squared-distance
/// transform of the grid (linear in its cells, [`squared_distance_1d`] along
/// the rows, then the columns): asking every rim cell for every enclosed one
/// cost their product, minutes on a loop completed centimetres wide.
fn room_of_cells(inside: &[bool], free: &[bool], nx: usize, nz: usize) -> Vec<Real> {
    let rim = rim_cells(inside, free, nx, nz);
    if !rim.iter().any(|&r| r) {
        return vec![0.0; nx * nz];
    }
    let d2 = squared_distance_to(&rim, nx, nz);
    (0..nx * nz)
        .map(|c| {
            if !inside[c] {
                return 0.0;
            }
            ((d2[c] as Real).sqrt() - 0.5).max(0.0) * CELL
        })
        .collect()
}

/// The blocked cells that touch an enclosed cell (8-neighbours).
fn rim_cells(inside: &[bool], free: &[bool], nx: usize, nz: usize) -> Vec<bool> {
    let mut rim = vec![false; nx * nz];
    for c in (0..nx * nz).filter(|&c| inside[c]) {
        let (i, k) = ((c % nx) as isize, (c / nx) as isize);
        for dk in -1..=1 {
            for di in -1..=1 {
                let (a, b) = (i + di, k + dk);
                if a < 0 || b < 0 || a >= nx as isize || b >= nz as isize {
                    continue;
                }
                let n = b as usize * nx + a as usize;
                rim[n] |= !free[n];
            }
        }
    }
    rim
}

/// Per cell: the squared distance (in cells²) to the nearest marked cell
/// (Felzenszwalb and Huttenlocher's separable transform; exact on the
/// grid, integers held in f64).
fn squared_distance_to(marked: &[bool], nx: usize, nz: usize) -> Vec<f64> {
    let mut d: Vec<f64> = marked.iter().map(|&m| if m { 0.0 } else { FAR }).collect();
    let mut line = Vec::with_capacity(nx.max(nz));
    for k in 0..nz {
        line.clear();
        line.extend_from_slice(&d[k * nx..(k + 1) * nx]);
        let out = squared_distance_1d(&line);
        d[k * nx..(k + 1) * nx].copy_from_slice(&out);
    }
    for i in 0..nx {
        line.clear();
        line.extend((0..nz).map(|k| d[k * nx + i]));
        for (k, v) in squared_distance_1d(&line).into_iter().enumerate() {
            d[k * nx + i] = v;
        }
    }
    d
}

/// "No marked cell on this line yet": larger than any squared distance on a
/// grid, small enough that sums of two stay exact in f64.
const FAR: f64 = 1e15;

/// min over p of ((q − p)² + f[p]) for every q: the lower envelope of the
/// parabolas rooted at each p.
fn squared_distance_1d(f: &[f64]) -> Vec<f64> {
    let n = f.len();
    let mut out = vec![0.0; n];
    if n == 0 {
        return out;
    }
    let mut roots = vec![0usize; n];
    let mut bounds = vec![0.0f64; n + 1];
    let mut k = 0;
    bounds[0] = f64::NEG_INFINITY;
    bounds[1] = f64::INFINITY;
    let cross = |q: usize, p: usize| {
        let (q, p) = (q as f64, p as f64);
        ((f[q as usize] + q * q) - (f[p as usize] + p * p)) / (2.0 * q - 2.0 * p)
    };
    for q in 1..n {
        let mut s = cross(q, roots[k]);
        while s <= bounds[k] {
            k -= 1;
            s = cross(q, roots[k]);
        }
        k += 1;
        roots[k] = q;
        bounds[k] = s;
        bounds[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while bounds[k + 1] < q as f64 {
            k += 1;
        }
        let d = q as f64 - roots[k] as f64;
        *o = d * d + f[roots[k]];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`room_of_cells`] as first written: every rim cell asked for every
    /// enclosed one.
    fn room_by_asking_every_rim_cell(inside: &[bool], free: &[bool], nx: usize, nz: usize) -> Vec<Real> {
        let rim = rim_cells(inside, free, nx, nz);
        let sites: Vec<(isize, isize)> = (0..nx * nz)
            .filter(|&c| rim[c])
            .map(|c| ((c % nx) as isize, (c / nx) as isize))
            .collect();
        (0..nx * nz)
            .map(|c| {
                if !inside[c] {
                    return 0.0;
                }
                let (i, k) = ((c % nx) as isize, (c / nx) as isize);
                let d2 = sites
                    .iter()
                    .map(|&(a, b)| (a - i).pow(2) + (b - k).pow(2))
                    .min()
                    .map_or(0.0, |d2| d2 as Real);
                (d2.sqrt() - 0.5).max(0.0) * CELL
            })
            .collect()
    }

    #[test]
    fn the_distance_transform_gives_every_cell_the_room_asking_every_rim_cell_gives() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for (nx, nz, blocked) in [
            (1, 1, 0.0),
            (7, 1, 0.3),
            (1, 9, 0.3),
            (23, 17, 0.2),
            (40, 55, 0.05),
            (31, 29, 0.6),
        ] {
            let free: Vec<bool> = (0..nx * nz).map(|_| rng.random::<f64>() >= blocked).collect();
            let inside: Vec<bool> = free.iter().map(|&f| f && rng.random::<f64>() < 0.7).collect();
            let fast = room_of_cells(&inside, &free, nx, nz);
            let slow = room_by_asking_every_rim_cell(&inside, &free, nx, nz);
            assert_eq!(
                fast.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                slow.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                "{nx} × {nz}"
            );
        }
    }
    use crate::scene::library::generate_mug;
    use crate::scene::mug::MugSplit;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A straight line along y through `(x, z)` of the plane y = 0, in the
    /// mug frame (how a level hook crosses a hanging mug's handle).
    fn across(x: Real, z: Real) -> [Vec3; 2] {
        [Vec3::new(x, -0.1, z), Vec3::new(x, 0.1, z)]
    }

    #[test]
    fn a_line_through_the_opening_threads_the_model_and_one_beside_it_does_not() {
        for i in 0..6 {
            let mug = generate_mug(2024, MugSplit::Train, i).unwrap();
            let cloud = mug.sample_cloud(2000, &mut ChaCha8Rng::seed_from_u64(i as u64));
            let m = CompletedMug::from_cloud(&cloud, 0.001).unwrap();
            let c = mug.opening_centre().unwrap();
            assert_eq!(
                m.threaded_by(across(c.x, c.z)),
                Some(true),
                "mug {i}: the opening's centre"
            );
            // Above the rim, beyond the handle's reach, through the body.
            let top = m.local_bounds().1.z;
            assert_eq!(
                m.threaded_by(across(c.x, top + 0.01)),
                Some(false),
                "mug {i}: above"
            );
            assert_eq!(
                m.threaded_by(across(0.2, c.z)),
                Some(false),
                "mug {i}: beyond the handle"
            );
            assert_eq!(
                m.threaded_by(across(0.0, c.z)),
                Some(false),
                "mug {i}: through the body"
            );
            // A line that misses the plane, or crosses it twice inside the opening, does not thread.
            let [a, _] = across(c.x, c.z);
            assert_eq!(
                m.threaded_by([a, a + Vec3::X * 0.01]),
                Some(false),
                "mug {i}: no crossing"
            );
            let [a, b] = across(c.x, c.z);
            assert_eq!(m.threaded_by([a, b, a]), Some(false), "mug {i}: back through");
        }
    }

    #[test]
    fn the_model_says_threaded_only_where_the_true_loop_is_threaded() {
        // Level lines across the plane y = 0 around the handle: where the
        // model says threaded, the true handle loop is threaded too (a hook
        // the model sends through its opening passes the real one); where the
        // true opening is wider than a rod the model mostly agrees.
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let (mut yes_wrong, mut yes, mut missed, mut roomy) = (0, 0, 0, 0);
        for i in 0..8 {
            let mug = generate_mug(2024, MugSplit::Train, i).unwrap();
            let cloud = mug.sample_cloud(2000, &mut ChaCha8Rng::seed_from_u64(40 + i as u64));
            let m = CompletedMug::from_cloud(&cloud, 0.001).unwrap();
            let handle = mug.handle.as_ref().unwrap();
            let clearance = mug.meta.handle_opening.unwrap().clearance;
            let c = mug.opening_centre().unwrap();
            for _ in 0..400 {
                let (x, z) = (
                    c.x + rng.random_range(-0.04..0.04),
                    c.z + rng.random_range(-0.05..0.05),
                );
                let [a, b] = across(x, z);
                let truth = handle.crossing(a, b).is_some();
                let said = m.threaded_by([a, b]).unwrap();
                if said {
                    yes += 1;
                    yes_wrong += !truth as usize;
                }
                // Well inside the true opening: a 5 mm rod would fit there.
                if (x - c.x).hypot(z - c.z) < clearance - 0.005 {
                    roomy += 1;
                    missed += !said as usize;
                }
            }
        }
        assert!(yes > 200, "{yes} lines said threaded");
        assert_eq!(
            yes_wrong, 0,
            "{yes_wrong} of {yes} lines said threaded miss the true loop"
        );
        assert!(
            missed * 20 <= roomy,
            "{missed} of {roomy} lines well inside the opening said not threaded"
        );
    }

    #[test]
    fn a_line_through_the_tube_is_shifted_to_cross_where_the_opening_has_room() {
        for i in 0..6 {
            let mug = generate_mug(2024, MugSplit::Train, i).unwrap();
            let cloud = mug.sample_cloud(2000, &mut ChaCha8Rng::seed_from_u64(i as u64));
            let m = CompletedMug::from_cloud(&cloud, 0.001).unwrap();
            let c = mug.opening_centre().unwrap();
            // From the opening's centre outward until the line meets the tube.
            let x = (0..60)
                .map(|k| c.x + k as Real * 0.0005)
                .find(|&x| m.depth(Vec3::new(x, 0.0, c.z)) > 0.0)
                .expect("the tube beyond the opening");
            let line = across(x, c.z);
            assert_eq!(m.threaded_by(line), Some(false), "mug {i}: in the tube");
            let (distance, along) = m.crossing_near_opening(line).unwrap();
            assert!(distance < 0.006, "mug {i}: {distance} m from the opening");
            assert!(along.y.abs() > 0.99, "mug {i}: direction {along:?}");
            let shifts = m.centring_shifts(line, 0.006);
            assert!(!shifts.is_empty(), "mug {i}: no shift");
            for (k, s) in shifts.iter().enumerate() {
                // The mug moved by `s`: the line, in its frame, by `-s`.
                let moved = line.map(|p| p - *s);
                assert!(s.y.abs() < 1e-6, "mug {i}: shift {s:?} leaves the plane");
                assert_eq!(m.threaded_by(moved), Some(true), "mug {i}: shift {k}");
                let at = Vec3::new(x - s.x, 0.0, c.z - s.z);
                assert!(m.depth(at) < 0.0, "mug {i}: shift {k} crosses in the model");
            }
            // Through the body, or beyond the handle: nothing to centre.
            assert!(
                m.centring_shifts(across(0.0, c.z), 0.006).is_empty(),
                "mug {i}: body"
            );
            assert!(
                m.centring_shifts(across(0.2, c.z), 0.006).is_empty(),
                "mug {i}: beyond"
            );
        }
    }

    #[test]
    fn a_view_without_the_handle_cannot_tell() {
        let mug = generate_mug(2024, MugSplit::Train, 2).unwrap();
        // The body alone: every point on the far side of the handle's plane sector.
        let cloud: Vec<Vec3> = mug
            .sample_cloud(3000, &mut ChaCha8Rng::seed_from_u64(3))
            .into_iter()
            .filter(|p| p.x < 0.0)
            .collect();
        let m = CompletedMug::from_cloud(&cloud, 0.001).unwrap();
        let c = mug.opening_centre().unwrap();
        assert_eq!(m.threaded_by(across(c.x, c.z)), None);
    }
}
