//! The handle's centreline as one smooth curve fitted to all its points.
//!
//! The parent module places a centreline point per observed tube point (from
//! its height above the loop's plane) and smooths them by their neighbours'
//! median. Each of those estimates scatters by millimetres — a side-face point
//! 1 mm nearer the plane than it should be moves its centre by √(2ρ·1 mm) —
//! and the rod meets the loop's inner face, where a millimetre decides. Every
//! point, though, says the same thing about one curve: it lies ρ from it in
//! 3-D, `√(d² + y²) = ρ` with d its distance from the centreline in the
//! plane. Fitting that to all points at once averages the noise over
//! hundreds of points instead of a handful.
//!
//! The curve is a clamped cubic B-spline in the xz-plane with
//! [`CONTROL_POINTS`] control points, parametrised along the loop, and the
//! tube's radius ρ a free parameter: Gauss–Newton on the point-to-curve
//! distance (each point's foot on the curve found anew every iteration),
//! Huber weights against stray points, and a second-difference penalty that
//! keeps the curve smooth where no point speaks. It starts from the
//! per-point centres, which put it on the right side of every point, and
//! orders them along the loop by their angle about a point of the body's
//! wall between the attachments.
//!
//! It declines ([`fit`] returns `None`, and the per-point centres are used)
//! when the points cover too little of the loop to pin a curve, when the fit
//! explains too few of them, or when its radius leaves the accepted range.

use nalgebra::{DMatrix, DVector};

use crate::geometry::{Real, Vec3};

/// Control points of the centreline spline.
const CONTROL_POINTS: usize = 10;
/// Gauss–Newton iterations at most.
const ITERATIONS: usize = 12;
/// Huber threshold of a point's residual (m): about the sensor's noise.
const HUBER: f64 = 0.001;
/// Weight of the spline's second differences, per point of the fit (a
/// smoothness prior: a bend of 1 mm between neighbouring control points
/// costs as much as `SMOOTHNESS` of the points being 1 mm off).
const SMOOTHNESS: f64 = 0.02;
/// The points must span this much of the loop's angle about the pivot (rad).
const MIN_SPAN: f64 = 1.2;
/// Most points a curve is fitted to (evenly strided beyond).
const MAX_POINTS: usize = 400;
/// Fewest points a curve is fitted to.
const MIN_POINTS: usize = 24;
/// Share of points within [`INLIER`] of the fitted tube below which the fit is refused.
const MIN_INLIERS: f64 = 0.7;
const INLIER: f64 = 0.002;
/// Weight of the prior that the tube's radius is the one it started from
/// (as many points' worth): the radius and the curve's position trade off
/// when the points show one face of the tube only.
const RHO_PRIOR_WEIGHT: f64 = 10.0;
/// A fit whose radius moved farther than this from the start is refused (m).
const MAX_RHO_CHANGE: Real = 0.0015;
/// Curve samples per metre of centreline in the result.
const SAMPLES_PER_M: f64 = 4000.0;

/// The fitted loop: dense samples of its centreline (xz) and the tube's radius.
pub(super) struct LoopFit {
    pub centres: Vec<(Real, Real)>,
    pub rho: Real,
    /// The loop plane's offset from the frame's y = 0 the fit found (m);
    /// this spline fits none (0).
    pub plane_offset: Real,
    /// The plane's turn about +z the fit found (rad; [`super::param_loop`]
    /// fits it when asked; this spline fits none, 0).
    pub yaw: Real,
}

/// Clamped uniform cubic B-spline basis: the 4 non-zero weights at `t ∈ [0, 1]`
/// and the index of the first control point they weigh.
fn basis(t: f64) -> (usize, [f64; 4]) {
    let spans = (CONTROL_POINTS - 3) as f64;
    let u = (t.clamp(0.0, 1.0) * spans).min(spans - 1e-9);
    let span = u.floor() as usize;
    // Knot vector of a clamped spline: 0,0,0,0,1,2,…,spans,spans,spans,spans.
    let knot = |i: isize| -> f64 { (i - 3).clamp(0, spans as isize) as f64 };
    let i = span + 3;
    // Cox–de Boor, degree 3, at u in [knot(i), knot(i+1)).
    let mut n = [0.0f64; 4];
    n[0] = 1.0;
    let (mut left, mut right) = ([0.0f64; 4], [0.0f64; 4]);
    for j in 1..=3 {
        left[j] = u - knot(i as isize + 1 - j as isize);
        right[j] = knot(i as isize + j as isize) - u;
        let mut saved = 0.0;
        for r in 0..j {
            let den = right[r + 1] + left[j - r];
            let temp = if den.abs() < 1e-12 { 0.0 } else { n[r] / den };
            n[r] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        n[j] = saved;
    }
    (span, n)
}

fn curve_at(ctrl: &[[f64; 2]], t: f64) -> [f64; 2] {
    let (first, w) = basis(t);
    let mut p = [0.0, 0.0];
    for (k, wk) in w.iter().enumerate() {
        p[0] += wk * ctrl[first + k][0];
        p[1] += wk * ctrl[first + k][1];
    }
    p
}

/// The curve sampled densely once per iteration: every point's foot is
/// looked up in it (a coarse scan, then the samples around the best), so the
/// spline is evaluated a few thousand times per iteration, not per point.
struct CurveTable {
    samples: Vec<[f64; 2]>,
}

/// Coarse samples of the scan, and dense samples between two of them.
const COARSE: usize = 64;
const FINE: usize = 32;

/// The basis at the table's parameters `i / (COARSE · FINE)`: it depends on
/// the parameter alone, so it is computed once per process instead of once
/// per sample and iteration (Cox–de Boor with its divisions was a fifth of
/// a completion's time). The same values as [`basis`] gives, so a table is
/// bit for bit what [`curve_at`] at each parameter gives (tested).
fn table_basis() -> &'static [(usize, [f64; 4])] {
    static BASIS: std::sync::OnceLock<Vec<(usize, [f64; 4])>> = std::sync::OnceLock::new();
    BASIS.get_or_init(|| {
        let n = COARSE * FINE;
        (0..=n).map(|i| basis(i as f64 / n as f64)).collect()
    })
}

impl CurveTable {
    fn new(ctrl: &[[f64; 2]]) -> CurveTable {
        CurveTable {
            samples: table_basis()
                .iter()
                .map(|(first, w)| {
                    // `curve_at`'s accumulation, in its order.
                    let mut p = [0.0, 0.0];
                    for (k, wk) in w.iter().enumerate() {
                        p[0] += wk * ctrl[first + k][0];
                        p[1] += wk * ctrl[first + k][1];
                    }
                    p
                })
                .collect(),
        }
    }

    /// The parameter of the curve point nearest `q`, and that point.
    fn foot(&self, q: [f64; 2]) -> (f64, [f64; 2]) {
        let dist2 = |c: &[f64; 2]| (c[0] - q[0]).powi(2) + (c[1] - q[1]).powi(2);
        let nearest = |range: std::ops::RangeInclusive<usize>, step: usize| {
            range
                .step_by(step)
                .map(|i| (i, dist2(&self.samples[i])))
                .fold((0, f64::INFINITY), |best, c| if c.1 < best.1 { c } else { best })
        };
        let last = self.samples.len() - 1;
        let (coarse, _) = nearest(0..=last, FINE);
        let (i, _) = nearest(coarse.saturating_sub(FINE)..=(coarse + FINE).min(last), 1);
        (i as f64 / last as f64, self.samples[i])
    }
}

/// Fit the loop to the handle `points` (model frame), starting from their
/// per-point centreline estimates `init` (same order) and tube radius `rho0`.
/// `pivot` (xz) is a point of the body's wall between the attachments: the
/// loop runs around it from one attachment to the other, so the angle about
/// it orders the points along the loop.
pub(super) fn fit(
    points: &[Vec3],
    init: &[(Real, Real)],
    rho0: Real,
    rho_range: (Real, Real),
    pivot: (Real, Real),
) -> Option<LoopFit> {
    if points.len() < MIN_POINTS || init.len() != points.len() {
        return None;
    }
    // A dense cloud is fitted on an even subset: the request path pays for it.
    let stride = points.len().div_ceil(MAX_POINTS);
    let points: Vec<Vec3> = points.iter().copied().step_by(stride).collect();
    let init: Vec<(Real, Real)> = init.iter().copied().step_by(stride).collect();
    let n = points.len();
    let angle: Vec<f64> = init
        .iter()
        .map(|c| ((c.1 - pivot.1) as f64).atan2((c.0 - pivot.0) as f64))
        .collect();
    let (a_lo, a_hi) = angle
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &a| {
            (lo.min(a), hi.max(a))
        });
    if a_hi - a_lo < MIN_SPAN {
        return None;
    }
    let q: Vec<[f64; 2]> = points.iter().map(|p| [p.x as f64, p.z as f64]).collect();
    let y: Vec<f64> = points.iter().map(|p| p.y as f64).collect();
    let m = CONTROL_POINTS;
    let np = 2 * m + 1;
    let smooth = (SMOOTHNESS * n as f64).sqrt();
    // Initial control points: the spline through the initial centres (linear
    // least squares at their angle parameters, with the smoothness penalty).
    let mut ctrl = {
        let mut a = DMatrix::<f64>::zeros(n + m - 2, m);
        let mut b = DMatrix::<f64>::zeros(n + m - 2, 2);
        for (i, (c, ang)) in init.iter().zip(&angle).enumerate() {
            let (first, w) = basis((ang - a_lo) / (a_hi - a_lo));
            for (k, wk) in w.iter().enumerate() {
                a[(i, first + k)] = *wk;
            }
            b[(i, 0)] = c.0 as f64;
            b[(i, 1)] = c.1 as f64;
        }
        for j in 1..m - 1 {
            let row = n + j - 1;
            a[(row, j - 1)] = smooth;
            a[(row, j)] = -2.0 * smooth;
            a[(row, j + 1)] = smooth;
        }
        let x = (a.transpose() * &a).cholesky()?.solve(&(a.transpose() * b));
        (0..m).map(|j| [x[(j, 0)], x[(j, 1)]]).collect::<Vec<_>>()
    };
    let mut rho = rho0 as f64;
    let residuals = |ctrl: &[[f64; 2]], rho: f64| -> Vec<(f64, f64, [f64; 2], f64)> {
        let table = CurveTable::new(ctrl);
        (0..n)
            .map(|i| {
                let (t, c) = table.foot(q[i]);
                let (dx, dz) = (q[i][0] - c[0], q[i][1] - c[1]);
                let d = dx.hypot(dz);
                let dist = d.hypot(y[i]);
                let dir = if d > 1e-9 { [dx / d, dz / d] } else { [0.0, 0.0] };
                (t, dist - rho, dir, if dist > 1e-9 { d / dist } else { 0.0 })
            })
            .collect()
    };
    for _ in 0..ITERATIONS {
        let res = residuals(&ctrl, rho);
        let mut jtj = DMatrix::<f64>::zeros(np, np);
        let mut jtr = DVector::<f64>::zeros(np);
        for &(t, e, dir, s) in &res {
            let w = if e.abs() <= HUBER { 1.0 } else { HUBER / e.abs() };
            // e = |q − C(t)|⊕y − ρ: moving a control point by δ moves C by
            // B·δ and e by −s·B·(dir·δ) (the foot stays put to first order).
            // A row's non-zeros: the 4 weighed control points' two
            // coordinates, and ρ.
            let (first, bw) = basis(t);
            let mut idx = [2 * m; 9];
            let mut val = [-1.0f64; 9];
            for (k, bk) in bw.iter().enumerate() {
                idx[2 * k] = 2 * (first + k);
                idx[2 * k + 1] = 2 * (first + k) + 1;
                val[2 * k] = -s * bk * dir[0];
                val[2 * k + 1] = -s * bk * dir[1];
            }
            for (&a, &va) in idx.iter().zip(&val) {
                jtr[a] += w * va * e;
                for (&b, &vb) in idx.iter().zip(&val) {
                    jtj[(a, b)] += w * va * vb;
                }
            }
        }
        // The smoothness penalty on second differences, both coordinates.
        let s2 = smooth * smooth;
        const COEF: [f64; 3] = [1.0, -2.0, 1.0];
        for (j, triple) in ctrl.windows(3).enumerate() {
            for axis in 0..2 {
                let idx = [2 * j + axis, 2 * (j + 1) + axis, 2 * (j + 2) + axis];
                let r: f64 = triple.iter().zip(COEF).map(|(c, k)| k * c[axis]).sum();
                for (a, ka) in idx.iter().zip(COEF) {
                    jtr[*a] += s2 * ka * r;
                    for (b, kb) in idx.iter().zip(COEF) {
                        jtj[(*a, *b)] += s2 * ka * kb;
                    }
                }
            }
        }
        // The prior on the radius: the robust estimate it started from.
        jtj[(2 * m, 2 * m)] += RHO_PRIOR_WEIGHT;
        jtr[2 * m] += RHO_PRIOR_WEIGHT * (rho - rho0 as f64);
        // A little damping keeps a step along a poorly pinned direction short.
        for a in 0..np {
            jtj[(a, a)] *= 1.0 + 1e-3;
            jtj[(a, a)] += 1e-9;
        }
        let step = jtj.cholesky()?.solve(&(-jtr));
        for j in 0..m {
            ctrl[j][0] += step[2 * j];
            ctrl[j][1] += step[2 * j + 1];
        }
        rho += step[2 * m];
        if !rho.is_finite() || step.amax() < 1e-6 {
            break;
        }
    }
    let res = residuals(&ctrl, rho);
    let inliers = res.iter().filter(|r| r.1.abs() <= INLIER).count();
    let rho = rho as Real;
    if !(rho_range.0..=rho_range.1).contains(&rho)
        || (rho - rho0).abs() > MAX_RHO_CHANGE
        || (inliers as f64) < MIN_INLIERS * n as f64
        || ctrl.iter().flatten().any(|v| !v.is_finite())
    {
        return None;
    }
    // The curve only where points have their feet (no extrapolation past them).
    let (t_lo, t_hi) = res
        .iter()
        .filter(|r| r.1.abs() <= INLIER)
        .fold((1.0f64, 0.0f64), |(lo, hi), r| (lo.min(r.0), hi.max(r.0)));
    let length: f64 = (0..64)
        .map(|i| {
            let (a, b) = (
                curve_at(&ctrl, i as f64 / 64.0),
                curve_at(&ctrl, (i + 1) as f64 / 64.0),
            );
            (a[0] - b[0]).hypot(a[1] - b[1])
        })
        .sum();
    let samples = ((length * (t_hi - t_lo) * SAMPLES_PER_M).ceil() as usize).max(2);
    let centres = (0..=samples)
        .map(|i| {
            let c = curve_at(&ctrl, t_lo + (t_hi - t_lo) * i as f64 / samples as f64);
            (c[0] as Real, c[1] as Real)
        })
        .collect();
    Some(LoopFit {
        centres,
        rho,
        plane_offset: 0.0,
        yaw: 0.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_curve_table_is_the_curve_at_its_parameters_bit_for_bit() {
        let ctrl: Vec<[f64; 2]> = (0..CONTROL_POINTS)
            .map(|j| {
                [
                    (j as f64 * 0.7).sin() * 0.03,
                    0.01 * j as f64 - 0.002 * (j * j) as f64,
                ]
            })
            .collect();
        let table = CurveTable::new(&ctrl);
        let n = COARSE * FINE;
        assert_eq!(table.samples.len(), n + 1);
        for (i, got) in table.samples.iter().enumerate() {
            let want = curve_at(&ctrl, i as f64 / n as f64);
            assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits), "sample {i}");
        }
    }

    #[test]
    fn the_basis_is_a_partition_of_unity_and_clamped_at_the_ends() {
        for i in 0..=100 {
            let (_, w) = basis(i as f64 / 100.0);
            assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert!(w.iter().all(|v| *v >= -1e-12));
        }
        let ctrl: Vec<[f64; 2]> = (0..CONTROL_POINTS).map(|j| [j as f64, (j * j) as f64]).collect();
        let (a, b) = (curve_at(&ctrl, 0.0), curve_at(&ctrl, 1.0));
        assert!((a[0] - 0.0).abs() < 1e-6 && (a[1] - 0.0).abs() < 1e-6);
        let last = (CONTROL_POINTS - 1) as f64;
        assert!(
            (b[0] - last).abs() < 1e-6 && (b[1] - last * last).abs() < 1e-6,
            "{b:?}"
        );
    }

    /// A half-ellipse loop (reach 25 mm, span 40 mm) and a round tube of
    /// radius 5 mm about it, seen from one side (+y, tilted toward +x): the
    /// tube's points facing that camera, with 1 mm noise along the line of sight.
    /// The test loop's centreline at `s ∈ [0, 1]`.
    fn loop_centre(s: f64) -> [f64; 2] {
        let a = std::f64::consts::PI * s;
        [0.04 + 0.025 * a.sin(), 0.06 + 0.02 * a.cos()]
    }

    /// A point of the tube and its foot on the centreline.
    type SeenPoint = (Vec3, [f64; 2]);

    /// Each point comes with its foot on the centreline.
    fn one_side_of_a_tube(rng: &mut impl rand::Rng) -> Vec<SeenPoint> {
        use rand_distr::{Distribution, Normal};
        let centre = loop_centre;
        let camera = [0.3f64, 0.8, 0.2];
        let len = (camera[0] * camera[0] + camera[1] * camera[1] + camera[2] * camera[2]).sqrt();
        let view = [camera[0] / len, camera[1] / len, camera[2] / len];
        let noise = Normal::new(0.0, 0.001).unwrap();
        let mut points = Vec::new();
        for i in 0..60 {
            let s = i as f64 / 59.0;
            let (c, c2) = (centre(s), centre((s + 1e-4).min(1.0)));
            let tangent = [c2[0] - c[0], c2[1] - c[1]];
            let tl = tangent[0].hypot(tangent[1]).max(1e-12);
            // In-plane normal of the loop, and the plane's normal +y.
            let normal = [-tangent[1] / tl, tangent[0] / tl];
            for k in 0..16 {
                let phi = std::f64::consts::TAU * k as f64 / 16.0;
                let n = [normal[0] * phi.cos(), phi.sin(), normal[1] * phi.cos()];
                if n[0] * view[0] + n[1] * view[1] + n[2] * view[2] <= 0.1 {
                    continue;
                }
                let e = noise.sample(rng);
                let p = Vec3::new(
                    (c[0] + 0.005 * n[0] + e * view[0]) as Real,
                    (0.005 * n[1] + e * view[1]) as Real,
                    (c[1] + 0.005 * n[2] + e * view[2]) as Real,
                );
                points.push((p, c));
            }
        }
        points
    }

    #[test]
    fn one_side_of_a_noisy_tube_gives_its_centreline_and_radius_within_a_millimetre() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let seen = one_side_of_a_tube(&mut rng);
        let centre = loop_centre;
        let points: Vec<Vec3> = seen.iter().map(|s| s.0).collect();
        // Start from centres 2 mm off toward +x, as the per-point estimates
        // scatter, and a radius 1 mm too large.
        let init: Vec<(Real, Real)> = seen
            .iter()
            .map(|s| ((s.1[0] + 0.002) as Real, s.1[1] as Real))
            .collect();
        let fit =
            fit(&points, &init, 0.006, (0.002, 0.012), (0.04, 0.06)).expect("a well-seen loop is fitted");
        assert!((fit.rho - 0.005).abs() < 0.0007, "radius {}", fit.rho);
        let truth: Vec<[f64; 2]> = (0..=400).map(|i| centre(i as f64 / 400.0)).collect();
        let mut worst: f64 = 0.0;
        for &(x, z) in &fit.centres {
            let d = truth
                .iter()
                .map(|t| (t[0] - x as f64).hypot(t[1] - z as f64))
                .fold(f64::INFINITY, f64::min);
            worst = worst.max(d);
        }
        assert!(
            worst < 0.001,
            "the fitted centreline strays {:.2} mm from the loop",
            worst * 1e3
        );
    }

    #[test]
    fn a_short_piece_of_the_loop_is_not_fitted() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let seen = one_side_of_a_tube(&mut rng);
        // Keep the points within 6 mm of the loop's mid-height: about 50° of
        // it, seen from the wall — too little to pin a curve.
        let (short, init): (Vec<Vec3>, Vec<(Real, Real)>) = seen
            .into_iter()
            .filter(|s| (s.0.z - 0.06).abs() < 0.006)
            .map(|s| (s.0, (s.1[0] as Real, s.1[1] as Real)))
            .unzip();
        assert!(short.len() >= MIN_POINTS, "{}", short.len());
        assert!(fit(&short, &init, 0.005, (0.002, 0.012), (0.04, 0.06)).is_none());
    }
}
