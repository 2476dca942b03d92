//! The handle's whole loop from a few parameters, fitted to the points seen.
//!
//! [`super::loop_fit`]'s spline follows the points wherever they are and
//! stops where they stop: a single view that shows the upper arm and the
//! outer arc leaves the lower arm (and the inner face behind it) out of the
//! model, and a rod that meets it there sinks unflagged. A mug's handle,
//! though, is one loop that leaves the body at one height and comes back at
//! another, bulging outward between — so a few numbers pin all of it, the
//! unseen parts included:
//!
//! - the heights where it leaves and rejoins the wall, `z_top` and `z_bot`;
//! - how far it reaches out of the wall, `reach`;
//! - how boxy it is across and along (superellipse exponents `px`, `pz`:
//!   1 is a half-ellipse, smaller is squarer), how its bulge is skewed up or
//!   down (`skew`, a power on the loop parameter) and whether its lower half
//!   leans back toward the body (`lean`);
//! - the tube's radius ρ;
//! - the offset y0 of the loop's plane from the frame's y = 0;
//! - when asked, the plane's turn about the body's axis (yaw): the frame the
//!   model is built in comes from the request (an estimate, a user's
//!   tracker), and its +x may miss the handle by degrees.
//!
//! At loop parameter s ∈ [0, 1] (0 at the upper attachment), with
//! a = π·s^skew and c = cos a, the centreline is z = z_mid + h·sign(c)|c|^pz
//! and x = wall(z) − [`ANCHOR`] + reach·sin(a)^px·(1 − lean·(1 − c)/2),
//! `wall(z)` being the body's outer radius (the tube is anchored in the
//! wall). Every seen tube point lies ρ from that curve in 3-D
//! (`√(d² + (y − y0)²) = ρ`, d its distance from the curve in the plane);
//! Levenberg–Marquardt with Huber weights fits the parameters to all points
//! at once from a few starting shapes, refining on the one that fits best
//! after a few iterations.
//!
//! **Why the plane's offset.** The model is built in the frame the body's
//! axis was refitted to ([`super::refit`]), and on one view the refit's
//! sideways offset is off by 1–3 mm in about one view in six, even from an
//! exact frame. A tube seen from one side then looks thinner or thicker by
//! as much (its points' heights above the plane are its radius), and a
//! thinner model lets a rod sink into the real tube: on training mugs, half
//! the rods sunk unflagged into a seen handle had ρ short by more than 15 %.
//! Where the view shows the tube's side and its front or back (a half of its
//! cross-section), the offset and ρ are both pinned; a side alone leaves
//! them to the priors.
//!
//! It declines ([`fit`] returns `None`) when the points are too few, when the
//! fitted loop explains too few of them, or when its radius or shape leaves
//! the accepted range; the caller then uses the spline.

use nalgebra::{SMatrix, SVector};

use crate::geometry::{Real, Vec3};

use super::loop_fit::LoopFit;

/// Parameters: z_top, z_bot, reach, ln px, ln pz, ln skew, lean, ρ, the
/// loop plane's offset y0 from the frame's y = 0, and its turn about +z (rad;
/// held at 0 unless the fit is asked for it).
const NP: usize = 10;
type Params = SVector<f64, NP>;

/// How far inside the body's outer surface the loop's ends are anchored (m).
const ANCHOR: f64 = 0.002;
/// Segments of the polyline a point's foot is found on.
const SEGMENTS: usize = 32;
/// Most points fitted (evenly strided beyond).
const MAX_POINTS: usize = 120;
/// Fewest points fitted.
const MIN_POINTS: usize = 12;
/// Levenberg–Marquardt iterations every starting shape gets, and the most
/// the best of them then gets in all (measured on training mugs: more
/// changed neither confusion figure beyond noise and cost 0.3 ms a view).
const SCOUT_ITERATIONS: usize = 3;
const ITERATIONS: usize = 16;
/// Huber threshold of a point's residual (m): about the sensor's noise.
const HUBER: f64 = 0.001;
/// A point within this of the fitted tube (m) is explained by it.
const INLIER: f64 = 0.002;
/// Share of points the fitted loop must explain.
const MIN_INLIERS: f64 = 0.8;
/// Weight of the prior that ρ is the robust estimate it started from (as
/// many points' worth), and the largest move from it accepted (m). Weaker
/// than the spline's: that estimate reads the points' heights above the
/// refitted frame's plane, which a millimetre of refit error biases, and the
/// plane's offset is fitted here.
const RHO_PRIOR_WEIGHT: f64 = 1.0;
const MAX_RHO_CHANGE: f64 = 0.003;
/// The largest move from the start's ρ accepted when the plane may turn:
/// that start reads the points' distances from the unturned plane, which a
/// turn of the frame by 8° widens by 4–6 mm.
const MAX_RHO_CHANGE_TURNED: f64 = 0.007;
/// Weight of the prior that the loop's plane is the frame's y = 0: an offset
/// of 2 mm costs as much as two points 1 mm off (m² per m²). Points on the
/// tube's side and on its front or back pin the offset; a side alone leaves
/// it to this prior.
const PLANE_PRIOR_WEIGHT: f64 = 0.5;
/// Weight of the prior that the plane's turn is 0 when it is fitted (m² per
/// rad²): 5° costs as much as two points 1 mm off.
const YAW_PRIOR_WEIGHT: f64 = 2.5e-4;
/// Largest turn fitted (rad).
const YAW_RANGE: f64 = 0.35;
/// Weight of the prior that the shape is a plain half-ellipse (m² per unit
/// of log²): a factor e in an exponent or the skew costs as much as twenty
/// points 1 mm off. It decides only what the points leave open.
const SHAPE_PRIOR_WEIGHT: f64 = 2.0 * 1e-5;
/// Accepted range of the exponents, the skew and the lean.
const EXPONENT_RANGE: (f64, f64) = (0.12, 2.0);
const SKEW_RANGE: (f64, f64) = (0.35, 2.8);
const LEAN_RANGE: (f64, f64) = (-0.6, 0.6);
/// Curve samples per metre of centreline in the result.
const SAMPLES_PER_M: f64 = 4000.0;

/// The loop's shape and the body it is anchored in.
struct Loop<'a> {
    wall: &'a dyn Fn(f64) -> f64,
}

impl Loop<'_> {
    /// The centreline's vertices at loop parameters `j / SEGMENTS`.
    fn polyline(&self, p: &Params) -> Vec<[f64; 2]> {
        self.vertices(p, false).0
    }

    /// The vertices and, when `grads`, their derivatives with respect to
    /// the parameters the curve is affine in at fixed exponents — z_top,
    /// z_bot, reach and lean (in that order) — which need no extra curve.
    #[allow(clippy::type_complexity)]
    fn vertices(&self, p: &Params, grads: bool) -> (Vec<[f64; 2]>, Vec<[[f64; 2]; 4]>) {
        let (z_mid, half, reach) = (0.5 * (p[0] + p[1]), 0.5 * (p[0] - p[1]), p[2]);
        let (px, pz, skew, lean) = (p[3].exp(), p[4].exp(), p[5].exp(), p[6]);
        let mut out = Vec::with_capacity(SEGMENTS + 1);
        let mut d = Vec::with_capacity(if grads { SEGMENTS + 1 } else { 0 });
        for j in 0..=SEGMENTS {
            let s = j as f64 / SEGMENTS as f64;
            let a = std::f64::consts::PI * s.powf(skew);
            let c = a.cos();
            let shape_z = c.signum() * c.abs().powf(pz);
            let z = z_mid + half * shape_z;
            let bulge = a.sin().max(0.0).powf(px);
            let back = 0.5 * (1.0 - c);
            let x = (self.wall)(z) - ANCHOR + reach * bulge * (1.0 - lean * back);
            out.push([x, z]);
            if grads {
                // The wall's slope (it is piecewise linear in z).
                const H: f64 = 1e-5;
                let slope = ((self.wall)(z + H) - (self.wall)(z - H)) / (2.0 * H);
                let (dz_top, dz_bot) = (0.5 * (1.0 + shape_z), 0.5 * (1.0 - shape_z));
                d.push([
                    [slope * dz_top, dz_top],
                    [slope * dz_bot, dz_bot],
                    [bulge * (1.0 - lean * back), 0.0],
                    [-reach * bulge * back, 0.0],
                ]);
            }
        }
        (out, d)
    }
}

/// Every [`COARSE`]-th vertex is looked at first; the foot is then sought
/// on the segments within [`COARSE`] of the nearest of them. The loop never
/// comes back within a few segments' length of itself (its arms leave the
/// body centimetres apart), so this finds the nearest segment of all.
const COARSE: usize = 4;

/// A point's foot on the polyline: its segment, the fraction along it, and
/// the foot.
fn foot(line: &[[f64; 2]], q: [f64; 2]) -> (usize, f64, [f64; 2]) {
    let d2 = |c: [f64; 2]| (q[0] - c[0]).powi(2) + (q[1] - c[1]).powi(2);
    let near = (0..line.len())
        .step_by(COARSE)
        .min_by(|&a, &b| d2(line[a]).total_cmp(&d2(line[b])))
        .unwrap_or(0);
    let segments = near.saturating_sub(COARSE)..(near + COARSE).min(line.len() - 1);
    let mut best = (f64::INFINITY, 0, 0.0, line[0]);
    for j in segments {
        let (a, b) = (line[j], line[j + 1]);
        let (ux, uz) = (b[0] - a[0], b[1] - a[1]);
        let len2 = ux * ux + uz * uz;
        let f = if len2 > 0.0 {
            (((q[0] - a[0]) * ux + (q[1] - a[1]) * uz) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let c = [a[0] + f * ux, a[1] + f * uz];
        let d = d2(c);
        if d < best.0 {
            best = (d, j, f, c);
        }
    }
    (best.1, best.2, best.3)
}

/// One point against the fitted tube.
#[derive(Clone, Copy)]
struct Residual {
    /// The foot's segment and the fraction along it.
    segment: usize,
    along: f64,
    /// √(d² + (y − y0)²) − ρ, d the point's distance from its foot in the plane.
    error: f64,
    /// The unit direction from the foot to the point in the plane.
    dir: [f64; 2],
    /// d / √(d² + (y − y0)²) and (y − y0) / √(d² + (y − y0)²).
    share: f64,
    lift: f64,
    /// The point's x and y in the plane's frame (turned by the yaw).
    turned: [f64; 2],
}

/// Every point's [`Residual`] and the total cost (Huber plus the priors).
fn residuals(
    shape: &Loop,
    p: &Params,
    q: &[[f64; 2]],
    y: &[f64],
    rho0: f64,
    fit_yaw: bool,
) -> (Vec<Residual>, f64) {
    let line = shape.polyline(p);
    // The points in the plane's frame, turned by the fitted yaw (at 0 the
    // same bits as given).
    let (sin, cos) = p[9].sin_cos();
    let res: Vec<Residual> = q
        .iter()
        .zip(y)
        .map(|(q, y)| {
            let (x, y) = (q[0] * cos + *y * sin, -q[0] * sin + *y * cos);
            let q = [x, q[1]];
            let (segment, along, c) = foot(&line, q);
            let (dx, dz) = (q[0] - c[0], q[1] - c[1]);
            let d = dx.hypot(dz);
            let lift = y - p[8];
            let dist = d.hypot(lift);
            let (share, lift) = if dist > 1e-12 {
                (d / dist, lift / dist)
            } else {
                (0.0, 0.0)
            };
            Residual {
                segment,
                along,
                error: dist - p[7],
                dir: if d > 1e-12 { [dx / d, dz / d] } else { [0.0, 0.0] },
                share,
                lift,
                turned: [x, y],
            }
        })
        .collect();
    let huber: f64 = res
        .iter()
        .map(|r| {
            let e = r.error.abs();
            if e <= HUBER {
                0.5 * e * e
            } else {
                HUBER * (e - 0.5 * HUBER)
            }
        })
        .sum();
    let priors: f64 = prior_rows(p, rho0, fit_yaw)
        .iter()
        .map(|(_, w, r)| 0.5 * w * r * r)
        .sum();
    (res, huber + priors)
}

/// The priors' residuals, as `(parameter, weight, value)` rows.
fn prior_rows(p: &Params, rho0: f64, fit_yaw: bool) -> [(usize, f64, f64); 6] {
    [
        (8, PLANE_PRIOR_WEIGHT, p[8]),
        // Held: a unit weight on a zero row keeps the step's yaw at 0.
        (9, if fit_yaw { YAW_PRIOR_WEIGHT } else { 1.0 }, p[9]),
        (7, RHO_PRIOR_WEIGHT, p[7] - rho0),
        (3, SHAPE_PRIOR_WEIGHT, p[3]),
        (4, SHAPE_PRIOR_WEIGHT, p[4]),
        (5, SHAPE_PRIOR_WEIGHT, p[5]),
    ]
}

/// Levenberg–Marquardt from `start`, at most `iterations` steps. A
/// residual's derivative comes from the polyline's at the point's foot (the
/// foot slides along the curve, which changes the distance only to second
/// order); the polyline's vertices are differentiated once per iteration, in
/// closed form for the parameters the curve is affine in and by forward
/// differences for the three exponents.
fn refine(
    shape: &Loop,
    mut p: Params,
    q: &[[f64; 2]],
    y: &[f64],
    rho0: f64,
    iterations: usize,
    fit_yaw: bool,
) -> (Params, f64) {
    let (mut res, mut cost) = residuals(shape, &p, q, y, rho0, fit_yaw);
    let mut lambda = 1e-3;
    for _ in 0..iterations {
        let (base, affine) = shape.vertices(&p, true);
        // d vertex / d parameter for the seven shape parameters: the
        // affine ones in closed form, the exponents by forward differences.
        let mut grads: Vec<Vec<[f64; 2]>> = vec![Vec::new(); 7];
        for (k, slot) in [0, 1, 2, 6].into_iter().enumerate() {
            grads[slot] = affine.iter().map(|g| g[k]).collect();
        }
        for k in 3..6 {
            const H: f64 = 1e-5;
            let mut pk = p;
            pk[k] += H;
            grads[k] = shape
                .polyline(&pk)
                .iter()
                .zip(&base)
                .map(|(m, b)| [(m[0] - b[0]) / H, (m[1] - b[1]) / H])
                .collect();
        }
        let mut jtj = SMatrix::<f64, NP, NP>::zeros();
        let mut jtr = Params::zeros();
        for r in &res {
            let w = if r.error.abs() <= HUBER {
                1.0
            } else {
                HUBER / r.error.abs()
            };
            let mut row = Params::zeros();
            for (k, g) in grads.iter().enumerate() {
                let (g0, g1) = (g[r.segment], g[r.segment + 1]);
                let dc = [
                    g0[0] + r.along * (g1[0] - g0[0]),
                    g0[1] + r.along * (g1[1] - g0[1]),
                ];
                row[k] = -r.share * (r.dir[0] * dc[0] + r.dir[1] * dc[1]);
            }
            row[7] = -1.0;
            row[8] = -r.lift;
            if fit_yaw {
                // Turning the plane by dθ moves the point's (x, y) in it by
                // (y, −x) dθ.
                row[9] = r.share * r.dir[0] * r.turned[1] - r.lift * r.turned[0];
            }
            jtj += w * row * row.transpose();
            jtr += w * r.error * row;
        }
        for (k, w, r) in prior_rows(&p, rho0, fit_yaw) {
            jtj[(k, k)] += w;
            jtr[k] += w * r;
        }
        let mut improved = false;
        for _ in 0..6 {
            let mut a = jtj;
            for k in 0..NP {
                a[(k, k)] += lambda * (jtj[(k, k)] + 1e-12);
            }
            let Some(chol) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = chol.solve(&(-jtr));
            let next = clamp(p + step);
            let (next_res, c) = residuals(shape, &next, q, y, rho0, fit_yaw);
            if c.is_finite() && c < cost {
                let small = step.amax() < 1e-7;
                (p, res, cost) = (next, next_res, c);
                lambda = (lambda * 0.3).max(1e-7);
                improved = true;
                if small {
                    return (p, cost);
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (p, cost)
}

/// Keeps a step's shape parameters where the curve stays a loop.
fn clamp(mut p: Params) -> Params {
    for k in [3, 4] {
        p[k] = p[k].clamp(EXPONENT_RANGE.0.ln(), EXPONENT_RANGE.1.ln());
    }
    p[5] = p[5].clamp(SKEW_RANGE.0.ln(), SKEW_RANGE.1.ln());
    p[6] = p[6].clamp(LEAN_RANGE.0, LEAN_RANGE.1);
    p[2] = p[2].max(0.0);
    p[9] = p[9].clamp(-YAW_RANGE, YAW_RANGE);
    p
}

/// Fit the loop to the handle's `points` (mug frame, handle toward +x in the
/// plane y = 0), starting from the tube radius `rho0`; `wall(z)` is the
/// body's outer radius at height z. With `fit_yaw` the plane may turn about
/// +z ([`LoopFit::yaw`]), and the centreline is then in the turned frame.
pub(super) fn fit(
    points: &[Vec3],
    rho0: Real,
    rho_range: (Real, Real),
    wall: &dyn Fn(f64) -> f64,
    fit_yaw: bool,
) -> Option<LoopFit> {
    if points.len() < MIN_POINTS {
        return None;
    }
    let stride = points.len().div_ceil(MAX_POINTS);
    let pts: Vec<Vec3> = points.iter().copied().step_by(stride).collect();
    let q: Vec<[f64; 2]> = pts.iter().map(|p| [p.x as f64, p.z as f64]).collect();
    let y: Vec<f64> = pts.iter().map(|p| p.y as f64).collect();
    let rho0 = rho0 as f64;
    let shape = Loop { wall };
    // The points' extent: the arms' outer faces lie ρ beyond the
    // attachments' heights, the arc's outer face ρ beyond the reach.
    let (z_lo, z_hi) = q.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
        (lo.min(p[1]), hi.max(p[1]))
    });
    let reach = q.iter().map(|p| p[0] - (wall)(p[1]) + ANCHOR).fold(0.0, f64::max) - rho0;
    let (z_top, z_bot) = (z_hi - rho0, z_lo + rho0);
    if z_top - z_bot < 2.0 * rho0 || reach <= rho0 {
        return None;
    }
    // A few starting shapes (round, D-like, boxy; skewed up or not), each
    // refined for a few iterations; the cheapest of them is refined on.
    let starts = [
        (1.0, 1.0, 1.0),
        (0.5, 0.8, 1.0),
        (0.25, 0.25, 1.0),
        (1.0, 1.0, 0.6),
    ];
    let (scouted, _) = starts
        .iter()
        .map(|&(px, pz, skew): &(f64, f64, f64)| {
            let start = Params::from_column_slice(&[
                z_top,
                z_bot,
                reach,
                px.ln(),
                pz.ln(),
                skew.ln(),
                0.0,
                rho0,
                0.0,
                0.0,
            ]);
            refine(&shape, start, &q, &y, rho0, SCOUT_ITERATIONS, fit_yaw)
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let (p, _) = refine(
        &shape,
        scouted,
        &q,
        &y,
        rho0,
        ITERATIONS - SCOUT_ITERATIONS,
        fit_yaw,
    );
    let (res, _) = residuals(&shape, &p, &q, &y, rho0, fit_yaw);
    let inliers = res.iter().filter(|r| r.error.abs() <= INLIER).count();
    let rho = p[7];
    if !(rho_range.0 as f64..=rho_range.1 as f64).contains(&rho)
        || (rho - rho0).abs()
            > if fit_yaw {
                MAX_RHO_CHANGE_TURNED
            } else {
                MAX_RHO_CHANGE
            }
        || (inliers as f64) < MIN_INLIERS * q.len() as f64
        || p[0] - p[1] < 2.0 * rho
        || p.iter().any(|v| !v.is_finite())
    {
        return None;
    }
    let line = shape.polyline(&p);
    let length: f64 = line
        .windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum();
    let samples = ((length * SAMPLES_PER_M).ceil() as usize).max(2);
    // Dense samples along the polyline's segments.
    let per = samples.div_ceil(SEGMENTS).max(1);
    let centres = line
        .windows(2)
        .flat_map(|w| {
            (0..per).map(move |i| {
                let f = i as f64 / per as f64;
                let c = [
                    w[0][0] + f * (w[1][0] - w[0][0]),
                    w[0][1] + f * (w[1][1] - w[0][1]),
                ];
                (c[0] as Real, c[1] as Real)
            })
        })
        .chain(line.last().map(|c| (c[0] as Real, c[1] as Real)))
        .collect();
    Some(LoopFit {
        centres,
        rho: rho as Real,
        plane_offset: p[8] as Real,
        yaw: p[9] as Real,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// The test body's wall: a straight cylinder of radius 40 mm.
    fn wall(_z: f64) -> f64 {
        0.04
    }

    /// The test handle's centreline at `s ∈ [0, 1]` (0 at the upper
    /// attachment): a half-ellipse anchored in the wall, reach 25 mm, from
    /// z = 80 mm down to 40 mm.
    fn centre(s: f64) -> [f64; 2] {
        let a = std::f64::consts::PI * s;
        [wall(0.0) - ANCHOR + 0.025 * a.sin(), 0.06 + 0.02 * a.cos()]
    }

    /// The tube (radius 5 mm, its plane at y = `y0`) as a camera in
    /// direction `camera` sees it: the points facing it, with 1 mm noise
    /// along the line of sight, on the part of the loop with s in `seen`.
    fn view(camera: [f64; 3], y0: f64, seen: std::ops::Range<f64>) -> Vec<Vec3> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let len = camera.iter().map(|c| c * c).sum::<f64>().sqrt();
        let v = camera.map(|c| c / len);
        let noise = Normal::new(0.0, 0.001).unwrap();
        let mut points = Vec::new();
        for i in 0..80 {
            let s = i as f64 / 79.0;
            if !seen.contains(&s) {
                continue;
            }
            let (c, c2) = (centre(s), centre((s + 1e-4).min(1.0)));
            let (tx, tz) = (c2[0] - c[0], c2[1] - c[1]);
            let tl = tx.hypot(tz).max(1e-12);
            let normal = [-tz / tl, tx / tl];
            for k in 0..16 {
                let phi = std::f64::consts::TAU * k as f64 / 16.0;
                let n = [normal[0] * phi.cos(), phi.sin(), normal[1] * phi.cos()];
                if n[0] * v[0] + n[1] * v[1] + n[2] * v[2] <= 0.1 {
                    continue;
                }
                let e = noise.sample(&mut rng);
                points.push(Vec3::new(
                    (c[0] + 0.005 * n[0] + e * v[0]) as Real,
                    (y0 + 0.005 * n[1] + e * v[1]) as Real,
                    (c[1] + 0.005 * n[2] + e * v[2]) as Real,
                ));
            }
        }
        points
    }

    /// The farthest the fitted centreline above height `z_min` strays from
    /// the true loop, and the farthest a point of the true loop lies from
    /// the fitted one (m).
    fn strays(fit: &LoopFit, z_min: f64) -> (f64, f64) {
        let truth: Vec<[f64; 2]> = (0..=400).map(|i| centre(i as f64 / 400.0)).collect();
        let dist = |a: [f64; 2], pts: &mut dyn Iterator<Item = [f64; 2]>| {
            pts.map(|b| (a[0] - b[0]).hypot(a[1] - b[1]))
                .fold(f64::INFINITY, f64::min)
        };
        let fitted: Vec<[f64; 2]> = fit.centres.iter().map(|c| [c.0 as f64, c.1 as f64]).collect();
        let out = fitted
            .iter()
            .filter(|c| c[1] >= z_min)
            .map(|&c| dist(c, &mut truth.iter().copied()))
            .fold(0.0, f64::max);
        // The true loop away from its anchors (inside the body the model
        // may end a little early or late).
        let missed = truth[20..380]
            .iter()
            .map(|&t| dist(t, &mut fitted.iter().copied()))
            .fold(0.0, f64::max);
        (out, missed)
    }

    #[test]
    fn a_loop_seen_in_part_is_completed_where_the_view_missed_it() {
        // The camera sees the upper 60 % of the loop from its side and a
        // little in front; the lower arm is hidden.
        let points = view([0.3, 0.8, 0.2], 0.0, 0.0..0.6);
        let fit = fit(&points, 0.0055, (0.002, 0.012), &wall, false).expect("a well-seen loop is fitted");
        assert!((fit.rho - 0.005).abs() < 0.0007, "radius {}", fit.rho);
        // Where the points are (s < 0.6: above z = 54 mm), the fit follows
        // the loop closely; the hidden lower arm comes from the shape alone
        // and closes within a few millimetres of the true one (3.7 mm when
        // written), where the spline leaves it out of the model.
        let (out, missed) = strays(&fit, centre(0.6)[1]);
        assert!(
            out < 0.0015,
            "the fitted loop strays {:.2} mm from the true one",
            out * 1e3
        );
        assert!(
            missed < 0.005,
            "the true loop lies {:.2} mm from the fitted one (the hidden arm)",
            missed * 1e3
        );
    }

    #[test]
    fn the_loops_plane_offset_is_fitted_when_the_view_pins_it() {
        // The loop's plane 2 mm off the frame's, seen from the side and the
        // front at once (the view pins the offset), with a first radius
        // guess 1 mm short as that offset would make it.
        let points = view([0.7, 0.7, 0.1], 0.002, 0.0..1.0);
        let fit = fit(&points, 0.004, (0.002, 0.012), &wall, false).expect("a well-seen loop is fitted");
        assert!(
            (fit.plane_offset - 0.002).abs() < 0.0007,
            "offset {}",
            fit.plane_offset
        );
        assert!((fit.rho - 0.005).abs() < 0.0007, "radius {}", fit.rho);
        assert!(strays(&fit, 0.0).0 < 0.0015);
    }

    #[test]
    fn the_planes_turn_is_fitted_when_asked_and_held_at_zero_otherwise() {
        // The loop seen from one side, in a frame turned 4° about +z (the
        // frame's +x misses the handle).
        let turn: Real = 4f32.to_radians();
        let rot = crate::geometry::Rot::from_rotation_z(turn);
        let points: Vec<Vec3> = view([0.3, 0.8, 0.2], 0.0, 0.0..1.0)
            .into_iter()
            .map(|p| rot * p)
            .collect();
        let turned = fit(&points, 0.0055, (0.002, 0.012), &wall, true).expect("a well-seen loop is fitted");
        // The fit turns the points back by the plane's yaw: −(−4°) = the turn.
        assert!(
            (turned.yaw - turn).abs() < 0.6f32.to_radians(),
            "yaw {:.2}°",
            turned.yaw.to_degrees()
        );
        let held = fit(&points, 0.0055, (0.002, 0.012), &wall, false);
        assert!(held.is_none_or(|f| f.yaw == 0.0));
    }

    #[test]
    fn points_that_are_no_loop_are_not_fitted() {
        // Too few points.
        let few: Vec<Vec3> = view([0.3, 0.8, 0.2], 0.0, 0.0..1.0)
            .into_iter()
            .take(MIN_POINTS - 1)
            .collect();
        assert!(fit(&few, 0.005, (0.002, 0.012), &wall, false).is_none());
        // A scatter over the handle's box that no tube explains.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        use rand::RngExt;
        let scatter: Vec<Vec3> = (0..200)
            .map(|_| {
                Vec3::new(
                    rng.random_range(0.042..0.07),
                    rng.random_range(-0.01..0.01),
                    rng.random_range(0.035..0.085),
                )
            })
            .collect();
        assert!(fit(&scatter, 0.005, (0.002, 0.012), &wall, false).is_none());
    }
}
