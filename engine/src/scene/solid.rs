//! Solids as unions of convex parts: exact overlap (separating-axis test per
//! part pair behind an AABB broad phase), point containment, and voxel occupancy.
//!
//! Why not parry's `query::contact`: parry 0.31's GJK/EPA reports penetrations
//! of several millimetres between some thin, separated polyhedra (a square mug
//! handle segment beside a tilted rod, pinned in `sat_rejects_a_false_contact`
//! of the integration tests). The separating-axis theorem over face normals and
//! edge–edge cross products is exact for convex polyhedra and gives the
//! penetration depth (the minimum overlap over all axes) directly. parry still
//! builds the hulls (`ConvexPolyhedron::from_convex_hull`) and their topology.
//!
//! Procedural assets emit their decomposition exactly (each part is the hull
//! of mesh vertices they already own, DESIGN §7), so the solid and the mesh
//! agree to the chord error of the tessellation.

use parry3d::shape::ConvexPolyhedron;

use crate::geometry::{Pose, Real, Vec3};

/// One convex piece of a solid, in the asset's frame.
#[derive(Clone)]
pub struct ConvexPart {
    /// parry's polyhedron, for the physics engine and for export.
    pub hull: ConvexPolyhedron,
    /// Hull vertices (local frame).
    points: Vec<Vec3>,
    /// Outward face planes `(n, d)`: inside ⇔ n·p ≤ d for all planes.
    planes: Vec<(Vec3, Real)>,
    /// Unit edge directions, parallel duplicates removed (SAT cross axes).
    edge_dirs: Vec<Vec3>,
    /// Per plane, min over the hull vertices of `n·p` (the max is the
    /// plane's offset): the part's own extent along its face normals, which
    /// every separating-axis test of it needs and which never changes.
    plane_lo: Vec<Real>,
    /// The hull vertices again, one array per coordinate, for the SAT's
    /// vectorised extents ([`Extents`]).
    soa: Extents,
    /// Local AABB centre and half-extents.
    centre: Vec3,
    half: Vec3,
}

impl std::fmt::Debug for ConvexPart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ConvexPart")
            .field("points", &self.points.len())
            .field("faces", &self.planes.len())
            .finish()
    }
}

impl ConvexPart {
    /// The convex hull of `points`; `None` if they are degenerate (flat or too few).
    ///
    /// The SAT axes and containment planes come from the hull's *triangles*, each
    /// plane offset by the true support value max_k n·p_k — not from parry's merged
    /// polygonal faces, whose topology (and so its normals and GJK support
    /// hill-climbing) is wrong for some hulls of two co-circular rings: a tube
    /// segment 2.6 mm clear of a rod read as 5.5 mm deep in both parry and a
    /// face-based SAT (`sat_ignores_broken_hull_topology`).
    pub fn from_points(points: &[Vec3]) -> Option<ConvexPart> {
        let (verts, tris) = parry3d::transformation::try_convex_hull(points).ok()?;
        if tris.len() < 4 {
            return None;
        }
        let hull = ConvexPolyhedron::from_convex_mesh(verts.clone(), &tris)?;
        let centroid = verts.iter().copied().sum::<Vec3>() / verts.len() as Real;
        let support = |n: Vec3| {
            verts
                .iter()
                .map(|p| n.dot(*p))
                .fold(Real::NEG_INFINITY, Real::max)
        };
        let mut planes: Vec<(Vec3, Real)> = Vec::new();
        let mut edge_dirs: Vec<Vec3> = Vec::new();
        let push_dir = |dirs: &mut Vec<Vec3>, d: Vec3| {
            if d != Vec3::ZERO && !dirs.iter().any(|q| q.cross(d).length_squared() < 1e-10) {
                dirs.push(d);
            }
        };
        for t in &tris {
            let [a, b, c] = t.map(|i| verts[i as usize]);
            let mut n = (b - a).cross(c - a).normalize_or_zero();
            if n == Vec3::ZERO {
                continue;
            }
            if n.dot(a - centroid) < 0.0 {
                n = -n;
            }
            if !planes.iter().any(|(m, _)| m.dot(n) > 1.0 - 1e-6) {
                planes.push((n, support(n)));
            }
            for (p, q) in [(a, b), (b, c), (c, a)] {
                push_dir(&mut edge_dirs, (q - p).normalize_or_zero());
            }
        }
        let (lo, hi) = verts.iter().fold(
            (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        let soa = Extents::of(&verts);
        let plane_lo = planes.iter().map(|&(n, _)| soa.along(n).0).collect();
        Some(ConvexPart {
            hull,
            points: verts,
            planes,
            edge_dirs,
            plane_lo,
            soa,
            centre: (lo + hi) * 0.5,
            half: (hi - lo) * 0.5,
        })
    }

    /// Lower bound on the distance from a local point outside the part to it
    /// (the largest plane excess; exact when the nearest feature is a face).
    pub fn outside_distance(&self, p: Vec3) -> Real {
        self.planes
            .iter()
            .map(|&(n, d)| n.dot(p) - d)
            .fold(Real::NEG_INFINITY, Real::max)
    }

    /// Hull vertices (local frame).
    pub fn points(&self) -> &[Vec3] {
        &self.points
    }

    /// Whether a local-frame point lies inside (within `margin` metres outside counts as inside).
    pub fn contains(&self, p: Vec3, margin: Real) -> bool {
        self.planes.iter().all(|&(n, d)| n.dot(p) <= d + margin)
    }

    /// Points on the part's surface no farther than `spacing` apart: each hull
    /// triangle's barycentric lattice (deterministic, no RNG).
    pub fn surface_samples(&self, spacing: Real) -> Vec<Vec3> {
        let Ok((verts, tris)) = parry3d::transformation::try_convex_hull(&self.points) else {
            return self.points.clone();
        };
        let mut out = verts.clone();
        for t in &tris {
            let [a, b, c] = t.map(|i| verts[i as usize]);
            let longest = a.distance(b).max(b.distance(c)).max(c.distance(a));
            let n = (longest / spacing).ceil().max(1.0) as usize;
            for i in 0..=n {
                for j in 0..=n - i {
                    let (u, v) = (i as Real / n as Real, j as Real / n as Real);
                    out.push(a + (b - a) * u + (c - a) * v);
                }
            }
        }
        out
    }

    /// World AABB `(centre, half)` of this part placed at `pose`.
    fn world_box(&self, pose: &Pose) -> (Vec3, Vec3) {
        crate::geometry::placed_box(pose, self.centre, self.half)
    }
}

/// A rigid solid: the union of its convex parts.
#[derive(Debug, Clone)]
pub struct Solid {
    pub parts: Vec<ConvexPart>,
}

/// The deepest interpenetration found between two solids.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Penetration {
    /// Penetration depth in metres (> 0 means the solids overlap).
    pub depth: Real,
    /// Indices of the deepest pair of parts.
    pub parts: (usize, usize),
}

impl Solid {
    /// Local bounds `(min, max)` over all parts.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.parts.iter().fold(
            (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(p.centre - p.half), hi.max(p.centre + p.half)),
        )
    }

    /// Is the local point inside any part?
    pub fn contains(&self, p: Vec3, margin: Real) -> bool {
        self.parts.iter().any(|part| {
            (p - part.centre)
                .abs()
                .cmple(part.half + Vec3::splat(margin))
                .all()
                && part.contains(p, margin)
        })
    }

    /// Deepest penetration between `self` at `pose_a` and `other` at `pose_b`,
    /// or `None` when no pair of parts touches.
    pub fn penetration(&self, pose_a: &Pose, other: &Solid, pose_b: &Pose) -> Option<Penetration> {
        let mut best: Option<Penetration> = None;
        self.for_each_near_pair(pose_a, other, pose_b, |i, j, pa, pb| {
            let depth = sat_depth(pa, pose_a, pb, pose_b);
            if depth > 0.0 && best.is_none_or(|b| depth > b.depth) {
                best = Some(Penetration { depth, parts: (i, j) });
            }
            false
        });
        best
    }

    /// Do the solids interpenetrate deeper than `tol` metres? Stops at the first
    /// pair that does, and tests each pair only until an axis rules it out
    /// ([`sat_depth_exceeds`]), so a clear overlap or a clear miss costs far
    /// less than [`Solid::penetration`].
    pub fn overlaps(&self, pose_a: &Pose, other: &Solid, pose_b: &Pose, tol: Real) -> bool {
        self.overlapping_pair(pose_a, other, pose_b, tol, 0).is_some()
    }

    /// [`Solid::overlaps`] that tests the part pairs from the flat index
    /// `first` (`i · other.parts.len() + j`) on, wrapping round, and names the
    /// pair it stopped at. The answer does not depend on `first` — any pair
    /// deeper than `tol` is found in any order — but a correction loop that
    /// starts where its last proposal overlapped finds the next overlap at
    /// once instead of after every pair before it.
    pub fn overlapping_pair(
        &self,
        pose_a: &Pose,
        other: &Solid,
        pose_b: &Pose,
        tol: Real,
        first: usize,
    ) -> Option<usize> {
        let nb = other.parts.len();
        let n = self.parts.len() * nb;
        if n == 0 {
            return None;
        }
        let boxes_a: Vec<(Vec3, Vec3)> = self.parts.iter().map(|p| p.world_box(pose_a)).collect();
        let boxes_b: Vec<(Vec3, Vec3)> = other.parts.iter().map(|p| p.world_box(pose_b)).collect();
        wrapping_from(first, n).find(|&f| {
            let (i, j) = (f / nb, f % nb);
            let ((ca, ha), (cb, hb)) = (boxes_a[i], boxes_b[j]);
            // Not "apart" (> 0), so that a NaN gap is tested, as in
            // `for_each_near_pair`.
            ((ca - cb).abs() - (ha + hb)).max_element().partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
                && sat_depth_exceeds(&self.parts[i], pose_a, &other.parts[j], pose_b, tol)
        })
    }

    /// Run `visit(i, j, part_i, part_j)` for every part pair whose world AABBs
    /// touch, until it returns true.
    fn for_each_near_pair(
        &self,
        pose_a: &Pose,
        other: &Solid,
        pose_b: &Pose,
        mut visit: impl FnMut(usize, usize, &ConvexPart, &ConvexPart) -> bool,
    ) {
        let boxes_b: Vec<(Vec3, Vec3)> = other.parts.iter().map(|p| p.world_box(pose_b)).collect();
        for (i, pa) in self.parts.iter().enumerate() {
            let (ca, ha) = pa.world_box(pose_a);
            for (j, pb) in other.parts.iter().enumerate() {
                let (cb, hb) = boxes_b[j];
                if ((ca - cb).abs() - (ha + hb)).max_element() > 0.0 {
                    continue; // AABBs apart: the parts cannot touch.
                }
                if visit(i, j, pa, pb) {
                    return;
                }
            }
        }
    }

    /// Occupancy on a regular grid of cell size `cell` covering the solid.
    pub fn voxelize(&self, cell: Real) -> VoxelGrid {
        VoxelGrid::from_solid(self, cell)
    }
}

/// Every index below `n`, from `first % n` on and wrapping round (none when
/// `n` is 0): the order of an overlap test that starts at a hint.
pub(crate) fn wrapping_from(first: usize, n: usize) -> impl Iterator<Item = usize> {
    let first = if n == 0 { 0 } else { first % n };
    (first..n).chain(0..first)
}

/// Penetration depth of two placed convex parts by the separating-axis theorem:
/// the smallest overlap of their projections over all candidate axes (face
/// normals of both, cross products of edge directions). ≤ 0 means separated.
pub fn sat_depth(a: &ConvexPart, pose_a: &Pose, b: &ConvexPart, pose_b: &Pose) -> Real {
    sat_walk(a, pose_a, b, pose_b, Real::NEG_INFINITY)
}

/// Whether `sat_depth(a, pose_a, b, pose_b) > tol`, stopping at the first axis
/// whose overlap leaves the running minimum at or below `tol`: the depth is a
/// minimum over axes, so it cannot rise above `tol` again, and the answer is
/// that of the full test, bit for bit (tested on random part pairs).
pub fn sat_depth_exceeds(a: &ConvexPart, pose_a: &Pose, b: &ConvexPart, pose_b: &Pose, tol: Real) -> bool {
    // The bound holds for a depth ≥ 0 only: a point outside a part by e
    // passes all its planes grown by e, a region wider than e at its corners.
    (tol >= 0.0 && deeply_inside(a, pose_a, b, pose_b, tol + CERTAIN_BY))
        || sat_walk(a, pose_a, b, pose_b, tol) > tol
}

/// How far beyond the tolerance [`deeply_inside`]'s bound must reach before
/// it answers for the separating-axis test: the two are computed along
/// different axes in f32, so their roundings (≲ 10⁻⁶ m at a metre from the
/// origin) must not decide a pose the full test would call the other way.
const CERTAIN_BY: Real = 1e-4;

/// Whether a point of one part lies deeper than `above` (≥ 0) inside the
/// other: then so does the separating-axis depth. A point `p` at depth `d` inside a
/// convex part (its distance to the nearest face plane) has the ball of
/// radius `d` about it inside the part, so along any axis the other part's
/// projection, which holds `p`'s, overlaps it by at least `d` on both sides.
/// The points tried are each part's hull vertices: a deeply sunk pose — the
/// correction loop's common case, where the full test must try every axis to
/// confirm the overlap — usually has one, and they cost one plane test
/// each until the first plane they are outside of.
fn deeply_inside(a: &ConvexPart, pose_a: &Pose, b: &ConvexPart, pose_b: &Pose, above: Real) -> bool {
    let inside = |of: &ConvexPart, pose_of: &Pose, into: &ConvexPart, pose_into: &Pose| {
        let to_into = pose_into.inverse() * *pose_of;
        of.points.iter().any(|&p| {
            let q = to_into.transform_point(p);
            (q - into.centre)
                .abs()
                .cmple(into.half - Vec3::splat(above))
                .all()
                && into.planes.iter().all(|&(n, d)| d - n.dot(q) > above)
        })
    };
    inside(a, pose_a, b, pose_b) || inside(b, pose_b, a, pose_a)
}

/// [`sat_depth`]'s axis loop, also stopping once the running minimum is at or
/// below `stop` (`−∞`: never early, the plain depth).
fn sat_walk(a: &ConvexPart, pose_a: &Pose, b: &ConvexPart, pose_b: &Pose, stop: Real) -> Real {
    thread_local! {
        /// B's points in A's frame and its rotated edge directions: buffers
        /// kept per thread, so that a test allocates nothing.
        static SCRATCH: std::cell::RefCell<(Extents, Vec<Vec3>)> = Default::default();
    }
    SCRATCH.with_borrow_mut(|(pts_b, edges_b)| sat_walk_in(a, pose_a, b, pose_b, stop, pts_b, edges_b))
}

fn sat_walk_in(
    a: &ConvexPart,
    pose_a: &Pose,
    b: &ConvexPart,
    pose_b: &Pose,
    stop: Real,
    pts_b: &mut Extents,
    edges_b: &mut Vec<Vec3>,
) -> Real {
    // Work in A's frame.
    let b_in_a = pose_a.inverse() * *pose_b;
    pts_b.fill(b.points().iter().map(|&p| b_in_a.transform_point(p)));
    let mut depth = Real::INFINITY;
    let mut test = |(a0, a1): (Real, Real), n: Vec3| -> bool {
        let (b0, b1) = pts_b.along(n);
        let overlap = (a1 - b0).min(b1 - a0);
        depth = depth.min(overlap);
        overlap <= 0.0 || depth <= stop
    };
    // Face normals first: most separated pairs fail here cheaply. A's own
    // extent along them was taken when the part was built.
    for (&(n, hi), &lo) in a.planes.iter().zip(&a.plane_lo) {
        if test((lo, hi), n) {
            return depth;
        }
    }
    let rot = b_in_a.rotation;
    for &(n, _) in &b.planes {
        let n = rot * n;
        if test(a.soa.along(n), n) {
            return depth;
        }
    }
    edges_b.clear();
    edges_b.extend(b.edge_dirs.iter().map(|&eb| rot * eb));
    for &ea in &a.edge_dirs {
        for &eb in edges_b.iter() {
            let n = ea.cross(eb);
            let len = n.length();
            let u = n / len;
            if len > 1e-5 && test(a.soa.along(u), u) {
                return depth;
            }
        }
    }
    depth
}

/// Points as three coordinate arrays, for [`Extents::along`].
#[derive(Debug, Clone, Default, PartialEq)]
struct Extents {
    x: Vec<Real>,
    y: Vec<Real>,
    z: Vec<Real>,
}

/// Lanes of [`Extents::along`]'s partial minima and maxima: independent
/// chains the compiler keeps in vector registers.
const EXTENT_LANES: usize = 8;

impl Extents {
    fn of(points: &[Vec3]) -> Extents {
        let mut e = Extents::default();
        e.fill(points.iter().copied());
        e
    }

    /// Replace the points, keeping the buffers.
    fn fill(&mut self, points: impl Iterator<Item = Vec3>) {
        self.x.clear();
        self.y.clear();
        self.z.clear();
        for p in points {
            self.x.push(p.x);
            self.y.push(p.y);
            self.z.push(p.z);
        }
    }

    /// `(min, max)` of `p·n` over the points. Bit for bit the fold over
    /// `p.dot(n)`: each product is glam's `(x·nx + y·ny) + z·nz`, and a
    /// minimum or maximum of finite values does not depend on the order.
    #[inline]
    fn along(&self, n: Vec3) -> (Real, Real) {
        let len = self.x.len();
        let mut lo = [Real::INFINITY; EXTENT_LANES];
        let mut hi = [Real::NEG_INFINITY; EXTENT_LANES];
        let whole = len - len % EXTENT_LANES;
        for base in (0..whole).step_by(EXTENT_LANES) {
            let (x, y, z) = (
                &self.x[base..base + EXTENT_LANES],
                &self.y[base..base + EXTENT_LANES],
                &self.z[base..base + EXTENT_LANES],
            );
            for l in 0..EXTENT_LANES {
                let d = x[l] * n.x + y[l] * n.y + z[l] * n.z;
                lo[l] = lo[l].min(d);
                hi[l] = hi[l].max(d);
            }
        }
        for i in whole..len {
            let d = self.x[i] * n.x + self.y[i] * n.y + self.z[i] * n.z;
            lo[0] = lo[0].min(d);
            hi[0] = hi[0].max(d);
        }
        (
            lo.iter().copied().fold(Real::INFINITY, Real::min),
            hi.iter().copied().fold(Real::NEG_INFINITY, Real::max),
        )
    }
}

/// A boolean occupancy grid in an asset's frame: cell (i, j, k) is occupied
/// when its centre lies inside the solid. Used for volume queries (C_GDC).
#[derive(Debug, Clone, PartialEq)]
pub struct VoxelGrid {
    /// Centre of cell (0, 0, 0).
    pub origin: Vec3,
    pub cell: Real,
    pub dims: [usize; 3],
    bits: Vec<u64>,
    occupied: usize,
    /// Per (i, j) column: the lowest and highest occupied k (`lo > hi` when empty).
    columns: Vec<(u32, u32)>,
    /// The same occupancy stored column by column, [`Self::column_words`] words
    /// per (i, j): a vertical drop reads one column's few contiguous words
    /// instead of one word per height, each `dims[0]·dims[1]` cells apart
    /// (C_GDC's inner loop, [`Self::add_vertical_drop_hits`]).
    column_bits: Vec<u64>,
    column_words: usize,
}

impl VoxelGrid {
    fn from_solid(solid: &Solid, cell: Real) -> VoxelGrid {
        assert!(cell > 0.0, "voxel cell size must be positive");
        let (lo, hi) = solid.bounds();
        let dims = [0, 1, 2].map(|a| (((hi[a] - lo[a]) / cell).ceil() as usize).max(1));
        let origin = lo + Vec3::splat(cell * 0.5);
        let n = dims[0] * dims[1] * dims[2];
        let mut grid = VoxelGrid {
            origin,
            cell,
            dims,
            bits: vec![0; n.div_ceil(64)],
            occupied: 0,
            columns: Vec::new(),
            column_bits: Vec::new(),
            column_words: dims[2].div_ceil(64),
        };
        // Per part, only the cells inside its AABB are tested.
        for part in &solid.parts {
            let plo = part.centre - part.half;
            let phi = part.centre + part.half;
            let range = |a: usize| {
                let i0 = (((plo[a] - origin[a]) / cell).floor().max(0.0)) as usize;
                let i1 = ((((phi[a] - origin[a]) / cell).ceil()) as usize).min(dims[a] - 1);
                i0..=i1
            };
            for k in range(2) {
                for j in range(1) {
                    for i in range(0) {
                        let idx = grid.index([i, j, k]);
                        if grid.bits[idx / 64] >> (idx % 64) & 1 == 1 {
                            continue;
                        }
                        if part.contains(grid.centre([i, j, k]), 0.0) {
                            grid.bits[idx / 64] |= 1 << (idx % 64);
                            grid.occupied += 1;
                        }
                    }
                }
            }
        }
        // One pass over the grid: each column's bits, and from them its
        // lowest and highest occupied k.
        let words = grid.column_words;
        let mut column_bits = vec![0u64; dims[0] * dims[1] * words];
        for c in 0..dims[0] * dims[1] {
            let (i, j) = (c % dims[0], c / dims[0]);
            for k in 0..dims[2] {
                if grid.is_set([i, j, k]) {
                    column_bits[c * words + k / 64] |= 1 << (k % 64);
                }
            }
        }
        grid.columns = column_bits
            .chunks(words.max(1))
            .map(|col| {
                let lo = col
                    .iter()
                    .position(|&w| w != 0)
                    .map_or(u32::MAX, |w| (w * 64) as u32 + col[w].trailing_zeros());
                let hi = col
                    .iter()
                    .rposition(|&w| w != 0)
                    .map_or(0, |w| (w * 64 + 63) as u32 - col[w].leading_zeros());
                (lo, hi)
            })
            .collect();
        grid.column_bits = column_bits;
        grid
    }

    fn is_set(&self, ijk: [usize; 3]) -> bool {
        let idx = self.index(ijk);
        self.bits[idx / 64] >> (idx % 64) & 1 == 1
    }

    /// Fractional cell coordinates of `p`, exactly as [`VoxelGrid::occupied_at`] computes them.
    fn cell_coords(&self, p: Vec3) -> Vec3 {
        (p - self.origin) / self.cell + Vec3::splat(0.5)
    }

    /// Could any point `a + dir·s` with `s` between the two ends be occupied?
    /// `false` is exact: [`VoxelGrid::occupied_at`] returns `false` for every
    /// point computed as `a + dir·s` with `s` in `[0, s_end]`. It holds
    /// because each coordinate of that float expression is monotone in `s`, so
    /// when both ends fall in one (i, j) column every point between does, and
    /// its k lies between the ends' k — then the column's occupied k-range decides.
    /// `true` means "test the points one by one".
    pub fn segment_may_hit(&self, a: Vec3, dir: Vec3, s_end: Real) -> bool {
        let (f0, f1) = (self.cell_coords(a), self.cell_coords(a + dir * s_end));
        if !(f0.is_finite() && f1.is_finite()) {
            return true;
        }
        let (x0, x1, y0, y1) = (f0.x, f1.x, f0.y, f1.y);
        if x0.max(x1) < 0.0 || y0.max(y1) < 0.0 || f0.z.max(f1.z) < 0.0 {
            return false;
        }
        if x0.min(x1) < 0.0 || y0.min(y1) < 0.0 {
            return true;
        }
        let (i, j) = (x0 as usize, y0 as usize);
        if i != x1 as usize || j != y1 as usize {
            return true;
        }
        if i >= self.dims[0] || j >= self.dims[1] {
            return false;
        }
        let (lo, hi) = self.columns[j * self.dims[0] + i];
        let k_lo = f0.z.min(f1.z).max(0.0) as u32;
        let k_hi = f0.z.max(f1.z) as u32;
        lo <= k_hi && hi >= k_lo
    }

    fn index(&self, [i, j, k]: [usize; 3]) -> usize {
        (k * self.dims[1] + j) * self.dims[0] + i
    }

    /// Centre of a cell in the asset frame.
    pub fn centre(&self, [i, j, k]: [usize; 3]) -> Vec3 {
        self.origin + Vec3::new(i as Real, j as Real, k as Real) * self.cell
    }

    /// Number of occupied cells.
    pub fn occupied_count(&self) -> usize {
        self.occupied
    }

    /// Occupied volume in m³.
    pub fn volume(&self) -> Real {
        self.occupied as Real * self.cell.powi(3)
    }

    /// Is the cell containing the local point `p` occupied? (false outside the grid)
    pub fn occupied_at(&self, p: Vec3) -> bool {
        let f = self.cell_coords(p);
        if f.min_element() < 0.0 {
            return false;
        }
        let ijk = [f.x as usize, f.y as usize, f.z as usize];
        if (0..3).any(|a| ijk[a] >= self.dims[a]) {
            return false;
        }
        let idx = self.index(ijk);
        self.bits[idx / 64] >> (idx % 64) & 1 == 1
    }

    /// Adds 1 to `hits[k]` for every k where `occupied_at(a + down·(k·step))`,
    /// for a drop straight down the grid's z axis (`down.x` and `down.y`
    /// zero, which is how world −z reads in a rack frame turned about z
    /// only). The same answers as calling [`VoxelGrid::occupied_at`] per
    /// height — the x and y of `a + down·s` are those of `a` exactly — but
    /// the column is found once, and a height costs one division instead of
    /// three (tested on 10⁵ drops). `false` (nothing added) when the drop is
    /// not vertical or `a` is not finite: the caller then asks per height.
    pub fn add_vertical_drop_hits(&self, a: Vec3, down: Vec3, step: Real, hits: &mut [usize]) -> bool {
        if down.x != 0.0 || down.y != 0.0 || !a.is_finite() || !down.z.is_finite() {
            return false;
        }
        let fx = (a.x - self.origin.x) / self.cell + 0.5;
        let fy = (a.y - self.origin.y) / self.cell + 0.5;
        if fx < 0.0 || fy < 0.0 {
            return true;
        }
        let (i, j) = (fx as usize, fy as usize);
        if i >= self.dims[0] || j >= self.dims[1] || hits.is_empty() {
            return true;
        }
        let fz_at = |k: usize| (a.z + down.z * (k as Real * step) - self.origin.z) / self.cell + 0.5;
        // The cell index is monotone in k (each operation rounds
        // monotonically), so the drop's cells lie between its ends': a drop
        // past the column's occupied range hits nothing, as
        // `segment_may_hit` argues.
        let column = j * self.dims[0] + i;
        let (lo, hi) = self.columns[column];
        let (f0, f1) = (fz_at(0), fz_at(hits.len() - 1));
        let (k_lo, k_hi) = (f0.min(f1).max(0.0) as u32, f0.max(f1).max(0.0) as u32);
        if lo > hi || lo > k_hi || hi < k_lo || f0.max(f1) < 0.0 {
            return true;
        }
        let bits = &self.column_bits[column * self.column_words..(column + 1) * self.column_words];
        for (k, h) in hits.iter_mut().enumerate() {
            let fz = fz_at(k);
            if fz < 0.0 {
                continue;
            }
            let kz = fz as usize;
            if kz < self.dims[2] && bits[kz / 64] >> (kz % 64) & 1 == 1 {
                *h += 1;
            }
        }
        true
    }

    /// Centres of all occupied cells (asset frame).
    pub fn occupied_centres(&self) -> Vec<Vec3> {
        let mut out = Vec::with_capacity(self.occupied);
        for k in 0..self.dims[2] {
            for j in 0..self.dims[1] {
                for i in 0..self.dims[0] {
                    let idx = self.index([i, j, k]);
                    if self.bits[idx / 64] >> (idx % 64) & 1 == 1 {
                        out.push(self.centre([i, j, k]));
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
    use crate::geometry::{pose, so3_exp};

    fn cube(half: Real) -> Solid {
        let pts: Vec<Vec3> = (0..8)
            .map(|i| {
                Vec3::new(
                    if i & 1 == 0 { -half } else { half },
                    if i & 2 == 0 { -half } else { half },
                    if i & 4 == 0 { -half } else { half },
                )
            })
            .collect();
        Solid {
            parts: vec![ConvexPart::from_points(&pts).unwrap()],
        }
    }

    /// The SAT as first written: every extent a fold of `p.dot(n)` over
    /// freshly transformed points. The vectorised [`sat_depth`] must return
    /// its value exactly.
    fn sat_depth_by_folds(a: &ConvexPart, pose_a: &Pose, b: &ConvexPart, pose_b: &Pose) -> Real {
        let b_in_a = pose_a.inverse() * *pose_b;
        let pts_b: Vec<Vec3> = b.points().iter().map(|&p| b_in_a.transform_point(p)).collect();
        let extent = |pts: &[Vec3], n: Vec3| {
            pts.iter()
                .fold((Real::INFINITY, Real::NEG_INFINITY), |(lo, hi), p| {
                    let d = p.dot(n);
                    (lo.min(d), hi.max(d))
                })
        };
        let mut depth = Real::INFINITY;
        // Each axis's overlap; the walk stops at the first separating one.
        let mut test = |n: Vec3| {
            let (a0, a1) = extent(a.points(), n);
            let (b0, b1) = extent(&pts_b, n);
            let overlap = (a1 - b0).min(b1 - a0);
            depth = depth.min(overlap);
            overlap <= 0.0
        };
        let rot = b_in_a.rotation;
        let mut axes = a
            .planes
            .iter()
            .map(|&(n, _)| n)
            .chain(b.planes.iter().map(|&(n, _)| rot * n));
        if axes.any(&mut test) {
            return depth;
        }
        for &ea in &a.edge_dirs {
            for &eb in &b.edge_dirs {
                let n = ea.cross(rot * eb);
                let len = n.length();
                if len > 1e-5 && test(n / len) {
                    return depth;
                }
            }
        }
        depth
    }

    /// A training mug at `poses` random poses around the first hook of
    /// standard rack `rack` — deep in it, grazing it, clear of it — and
    /// `visit(mug part, mug pose, rack part)` for every part pair at each.
    fn part_pairs_around_the_first_hook(
        rack: usize,
        seed: u64,
        poses: usize,
        mut visit: impl FnMut(&ConvexPart, &Pose, &ConvexPart),
    ) {
        use crate::scene::library::generate_mug;
        use rand::{RngExt, SeedableRng};
        let mug = generate_mug(2024, crate::scene::mug::MugSplit::Train, 0).unwrap();
        let rack = crate::scene::Rack::generate(&crate::scene::rack::standard_racks()[rack]).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        for _ in 0..poses {
            let (at, _) = rack.hooks[0].point_at(rng.random_range(0.2..1.0));
            let p = pose(
                crate::geometry::random_rotation(&mut rng),
                at + crate::geometry::random_unit_vector(&mut rng) * rng.random_range(0.0..0.08),
            );
            for pa in &mug.solid.parts {
                for pb in &rack.solid.parts {
                    visit(pa, &p, pb);
                }
            }
        }
    }

    #[test]
    fn the_vectorised_sat_equals_the_plain_folds() {
        let mut overlapping = 0;
        part_pairs_around_the_first_hook(2, 9, 300, |pa, p, pb| {
            let want = sat_depth_by_folds(pa, p, pb, &Pose::IDENTITY);
            let got = sat_depth(pa, p, pb, &Pose::IDENTITY);
            // Equal values (a zero may differ in sign: min(−0, +0) is either).
            assert!(got == want, "{got} vs {want}");
            overlapping += usize::from(want > 0.0);
        });
        assert!(overlapping > 100, "{overlapping} overlapping pairs");
    }

    /// [`deeply_inside`]'s claim, apart from its slack: a hull vertex at
    /// depth `d` inside the other part puts the separating-axis depth at `d`
    /// or more (to f32 rounding, far below [`CERTAIN_BY`]), on pairs deep in
    /// the rod, grazing it and clear of it.
    #[test]
    fn a_vertex_deep_inside_bounds_the_sat_depth_from_below() {
        let depth_in = |q: Vec3, into: &ConvexPart| {
            into.planes
                .iter()
                .map(|&(n, d)| d - n.dot(q))
                .fold(Real::INFINITY, Real::min)
        };
        let (mut inside, mut worst) = (0, Real::INFINITY);
        part_pairs_around_the_first_hook(1, 11, 400, |pa, p, pb| {
            let vertex_depth = pa
                .points
                .iter()
                .map(|&v| depth_in(p.transform_point(v), pb))
                .chain(
                    pb.points
                        .iter()
                        .map(|&v| depth_in(p.inverse_transform_point(v), pa)),
                )
                .fold(Real::NEG_INFINITY, Real::max);
            if vertex_depth > 0.0 {
                inside += 1;
                let sat = sat_depth(pa, p, pb, &Pose::IDENTITY);
                worst = worst.min(sat - vertex_depth);
                assert!(
                    sat >= vertex_depth - 1e-6,
                    "SAT {sat} below a vertex {vertex_depth} deep"
                );
                // And the shortcut agrees with its own bound.
                assert!(
                    deeply_inside(pa, p, pb, &Pose::IDENTITY, vertex_depth * 0.5),
                    "a vertex {vertex_depth} deep was not found"
                );
            }
        });
        assert!(inside > 100, "{inside} pairs with a vertex inside");
        assert!(worst > -1e-6, "{worst}");
    }

    #[test]
    fn the_early_exit_overlap_test_answers_as_the_full_depth_does() {
        let (mut pairs, mut hits, mut by_vertex) = (0, 0, 0);
        part_pairs_around_the_first_hook(0, 7, 500, |pa, p, pb| {
            let depth = sat_depth(pa, p, pb, &Pose::IDENTITY);
            for tol in [-0.001, 0.0, 0.0005, 0.002] {
                assert_eq!(
                    sat_depth_exceeds(pa, p, pb, &Pose::IDENTITY, tol),
                    depth > tol,
                    "tol {tol}, depth {depth}"
                );
            }
            pairs += 1;
            hits += usize::from(depth > 0.0005);
            by_vertex += usize::from(deeply_inside(pa, p, pb, &Pose::IDENTITY, 0.0005 + CERTAIN_BY));
        });
        assert!(hits > 100 && hits < pairs, "{hits} of {pairs} pairs overlap");
        // Both ways of answering were taken: the vertex bound and the axes.
        assert!(
            by_vertex > 20 && by_vertex < hits,
            "{by_vertex} of {hits} decided by a vertex"
        );
    }

    #[test]
    fn penetration_depth_of_two_cubes_is_the_overlap() {
        let a = cube(0.05);
        let pa = Pose::IDENTITY;
        // Cubes of side 0.1 with centres 0.097 apart along x overlap by 3 mm.
        let pb = pose(crate::geometry::Rot::IDENTITY, Vec3::new(0.097, 0.0, 0.0));
        let p = a.penetration(&pa, &a, &pb).expect("overlap");
        assert!((p.depth - 0.003).abs() < 1e-5, "depth {}", p.depth);
        assert!(a.overlaps(&pa, &a, &pb, 0.0005));
        assert!(!a.overlaps(&pa, &a, &pb, 0.004));
        let apart = pose(so3_exp(Vec3::new(0.3, 0.2, 0.1)), Vec3::new(0.3, 0.0, 0.0));
        assert!(a.penetration(&pa, &a, &apart).is_none());
    }

    /// Two skew tube segments (a rod and a handle piece) built like the assets'
    /// parts, against the exact answer: axis distance minus the radii. parry 0.31's
    /// own segment–segment distance is wrong for this very pair (11.97 mm vs 3.81 mm).
    #[test]
    fn sat_depth_of_crossing_tubes_matches_the_axis_distance() {
        use crate::scene::mesh::{circle_profile, sweep};
        let tube = |a: Vec3, b: Vec3, r: Real, n: usize| {
            let (_, rings) = sweep(&[a, b], &circle_profile(r, n), Vec3::Z);
            let pts: Vec<Vec3> = rings.concat();
            ConvexPart::from_points(&pts).unwrap()
        };
        let rod = tube(
            Vec3::new(-0.052, 0.0, 0.3),
            Vec3::new(-0.072, 0.0, 0.3),
            0.005,
            16,
        );
        for (lift, expect_overlap) in [(0.0038, true), (0.012, false)] {
            // A handle piece crossing the rod at right angles, `lift` above its axis.
            let h0 = Vec3::new(-0.0633, -0.008, 0.3 + lift);
            let h1 = Vec3::new(-0.0633, 0.008, 0.3 + lift);
            let handle = tube(h0, h1, 0.0044, 12);
            let d = sat_depth(&handle, &Pose::IDENTITY, &rod, &Pose::IDENTITY);
            // Polygonal tubes are inscribed: up to r(1 − cos(π/n)) thinner than round ones.
            let exact = 0.0094 - lift;
            let slack = 0.005 * (1.0 - (std::f32::consts::PI / 16.0).cos())
                + 0.0044 * (1.0 - (std::f32::consts::PI / 12.0).cos());
            if expect_overlap {
                assert!(
                    d <= exact + 1e-5 && d >= exact - slack - 1e-5,
                    "depth {d}, exact {exact}"
                );
            } else {
                assert!(d < 0.0, "separated tubes read as {d} deep");
            }
        }
    }

    #[test]
    fn voxel_volume_matches_the_cube() {
        let s = cube(0.05);
        let g = s.voxelize(0.002);
        assert!((g.volume() - 0.001).abs() / 0.001 < 0.02, "{}", g.volume());
        assert!(g.occupied_at(Vec3::ZERO));
        assert!(!g.occupied_at(Vec3::new(0.06, 0.0, 0.0)));
        assert_eq!(g.occupied_centres().len(), g.occupied_count());
    }

    #[test]
    fn containment_uses_face_planes() {
        let s = cube(0.05);
        assert!(s.contains(Vec3::new(0.049, -0.049, 0.0), 0.0));
        assert!(!s.contains(Vec3::new(0.051, 0.0, 0.0), 0.0));
        assert!(s.contains(Vec3::new(0.051, 0.0, 0.0), 0.002));
    }
}
