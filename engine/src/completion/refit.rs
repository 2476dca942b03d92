//! The body axis an unknown mug is completed about, refitted from its points.
//!
//! The completion (the parent module) trusts two facts of the frame it is
//! given: the body's axis is +z, and the handle's loop lies in the plane
//! y = 0. A user's frame is never exact — it is estimated from the same cloud
//! (`crate::estimate`) or measured by their own perception — and a frame 5°/5
//! mm off the axis widens the body of revolution by as much, into the handle's
//! opening, and tilts the handle's slab away from the tube. The wall's points
//! say where the axis is: the wall is a surface of revolution whose radius is
//! a quadratic in the height (straight, narrowing, flared or bellied walls).
//! Its axis (offset and tilt) and the profile's three coefficients are fitted
//! by Gauss–Newton to the outer-wall points, with a Gaussian prior that the
//! given frame is about right ([`PRIOR_OFFSET`], [`PRIOR_TILT`]): one view
//! shows about a quarter of the wall, which pins the axis only loosely, and
//! the prior keeps an ill-posed fit where the frame put it. A fit that lands
//! farther than [`MAX_OFFSET`] / [`MAX_TILT_DEG`] from the given frame is
//! discarded, and so is one that does not explain the wall better than the
//! given axis by more than chance allows (the Bayesian information criterion
//! of its four extra parameters): fitted to a quarter of a noisy wall, it
//! leaned a few degrees toward the noise, and at the handle's height a
//! degree moves the loop's plane by a millimetre or more.
//!
//! Only the wall on the camera's side is fitted ([`outer_side`]): a view over
//! the rim also shows the far side's inner wall, and a refit that leaned
//! toward it passed the information criterion. With an exact frame, on 200
//! single views of training mugs (`lab/tests/completion.rs`), the refit
//! turned the frame by more than 1° in 23 views before, 7 after.
//!
//! Measured in `lab/tests/completion.rs` (held-out mugs, one view, no margin):
//! with a frame 5°/5 mm off, the refit keeps 76 % of truly free poses free
//! instead of 49 %; with an exact frame it costs about two points of flagged
//! deep poses (81 % instead of 83 %) and nothing of free ones (95 %). Its
//! sideways offset on one view is the least sure of its parameters; the
//! handle's loop fit takes its plane's offset from the handle's own points
//! (`param_loop`).
//! `GdcParams::unknown_mug_refit_axis` turns it off. The
//! handle plane's azimuth is *not* refitted: the slope of the handle points'
//! y over x, tried, kept only 72 % of free poses free on exact frames (84 %
//! without) — one face of a tube seen at an angle is no unbiased sample of
//! its plane.

use crate::geometry::{Pose, Real, Rot, Vec3, pose};

/// Prior standard deviation of the given frame's axis offset (m) and tilt (rad).
const PRIOR_OFFSET: f64 = 0.005;
const PRIOR_TILT: f64 = 0.09;
/// Standard deviation of a wall point about the fitted wall (m): 1 mm sensor
/// noise plus the wall's departure from the profile.
const WALL_NOISE: f64 = 0.0015;
/// Points farther than this from the wall (m) are not wall points (the inner
/// wall seen over the rim, the handle, a flying pixel).
const WALL_BAND: f64 = 0.0025;
/// Wall points the fit uses at most (evenly strided): the request path pays for it.
const MAX_WALL_POINTS: usize = 400;
/// A refit moving the frame farther than this is discarded.
const MAX_OFFSET: f64 = 0.015;
const MAX_TILT_DEG: f64 = 15.0;
/// Wall parameters: axis through (ox, oy, 0) along (tx, ty, 1), radius
/// r0 + r1·h + r2·h² at height h along it (straight, narrowing, flared or
/// bellied walls).
type Params = [f64; NP];
const NP: usize = 7;

fn axis_dir(t: &Params) -> [f64; 3] {
    let n = (t[2] * t[2] + t[3] * t[3] + 1.0).sqrt();
    [t[2] / n, t[3] / n, 1.0 / n]
}

/// Signed distance of `p` from the wall `t` (m, > 0 outside).
fn wall_residual(t: &Params, p: [f64; 3]) -> f64 {
    let u = axis_dir(t);
    let v = [p[0] - t[0], p[1] - t[1], p[2]];
    let h = v[0] * u[0] + v[1] * u[1] + v[2] * u[2];
    let w = [v[0] - h * u[0], v[1] - h * u[1], v[2] - h * u[2]];
    (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt() - (t[4] + t[5] * h + t[6] * h * h)
}

/// Solve the NP×NP system `a x = b` (Gaussian elimination, partial pivoting).
fn solve(mut a: [[f64; NP]; NP], mut b: [f64; NP]) -> Option<[f64; NP]> {
    for c in 0..NP {
        let pivot = (c..NP).max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))?;
        if a[pivot][c].abs() < 1e-18 {
            return None;
        }
        a.swap(c, pivot);
        b.swap(c, pivot);
        for r in c + 1..NP {
            let (upper, lower) = a.split_at_mut(r);
            let (pivot_row, row) = (&upper[c], &mut lower[0]);
            let f = row[c] / pivot_row[c];
            for (x, p) in row[c..].iter_mut().zip(&pivot_row[c..]) {
                *x -= f * p;
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = [0.0; NP];
    for c in (0..NP).rev() {
        let s: f64 = (c + 1..NP).map(|k| a[c][k] * x[k]).sum();
        x[c] = (b[c] - s) / a[c][c];
    }
    Some(x)
}

/// Gauss–Newton fit of the wall's parameters `free` (the others held at
/// their value in `t`) to `points`, with the prior on (ox, oy, tx, ty);
/// `None` when the system is singular or the result not finite.
fn fit_wall(points: &[[f64; 3]], mut t: Params, free: std::ops::Range<usize>) -> Option<Params> {
    let prior = [PRIOR_OFFSET, PRIOR_OFFSET, PRIOR_TILT, PRIOR_TILT];
    for _ in 0..8 {
        let mut jtj = [[0.0; NP]; NP];
        let mut jtr = [0.0; NP];
        for &p in points {
            let r = wall_residual(&t, p) / WALL_NOISE;
            // Held parameters' derivatives stay 0: their rows are replaced below.
            let mut j = [0.0; NP];
            for k in free.clone() {
                let h = 1e-6;
                let (mut a, mut b) = (t, t);
                a[k] += h;
                b[k] -= h;
                j[k] = (wall_residual(&a, p) - wall_residual(&b, p)) / (2.0 * h * WALL_NOISE);
            }
            for a in 0..NP {
                jtr[a] += j[a] * r;
                for b in 0..NP {
                    jtj[a][b] += j[a] * j[b];
                }
            }
        }
        for (k, s) in prior.iter().enumerate() {
            jtj[k][k] += 1.0 / (s * s);
            jtr[k] += t[k] / (s * s);
        }
        // Held parameters take no step: their rows and columns are the identity's.
        for k in (0..NP).filter(|k| !free.contains(k)) {
            jtj[k] = [0.0; NP];
            for row in &mut jtj {
                row[k] = 0.0;
            }
            jtj[k][k] = 1.0;
            jtr[k] = 0.0;
        }
        let step = solve(jtj, jtr.map(|x| -x))?;
        for k in 0..NP {
            t[k] += step[k];
        }
        if step.iter().all(|s| s.abs() < 1e-7) {
            break;
        }
    }
    t.iter().all(|x| x.is_finite()).then_some(t)
}

/// [`fit_wall`] of the parameters `free` to the points within [`WALL_BAND`]
/// of the wall, the band taken anew from each of two fits (the first from
/// `t`); `None` when fewer than 40 points lie in it or a fit fails.
fn fit_in_band(pts: &[[f64; 3]], mut t: Params, free: std::ops::Range<usize>) -> Option<Params> {
    for _ in 0..2 {
        let near: Vec<[f64; 3]> = pts
            .iter()
            .copied()
            .filter(|&p| wall_residual(&t, p).abs() < WALL_BAND)
            .collect();
        if near.len() < 40 {
            return None;
        }
        t = fit_wall(&near, t, free.clone())?;
    }
    Some(t)
}

/// Least-squares line r = a + b·z of (z, r) pairs.
fn fit_line(zr: &[(f64, f64)]) -> (f64, f64) {
    let n = zr.len().max(1) as f64;
    let (mz, mr) = zr.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    let (sxy, sxx) = zr.iter().fold((0.0, 0.0), |a, p| {
        (a.0 + (p.0 - mz) * (p.1 - mr), a.1 + (p.0 - mz) * (p.0 - mz))
    });
    let b = if sxx > 1e-12 { sxy / sxx } else { 0.0 };
    (mr - b * mz, b)
}

/// Whether the refitted axis `t` explains the wall's points better than the
/// given axis does by more than its four extra parameters can by chance (the
/// Bayesian information criterion, 4·ln n, on the squared residuals in units
/// of [`WALL_NOISE`]): a quarter of a wall seen with 1 mm noise lets a fit
/// lean a few degrees toward the noise, and an exact frame must not move.
/// Both are judged on the same points (those within [`WALL_BAND`] of either),
/// the given axis with its own best profile, fitted as the refit is (in its
/// band, robustly, from the same start). A plain least-squares profile of
/// every point near either wall was pulled by the inner wall seen over a
/// thick rim, and the given axis looked worse than it is.
fn moving_explains_the_wall(pts: &[[f64; 3]], start: Params, t: &Params) -> bool {
    let Some(given) = fit_in_band(pts, start, 4..NP) else {
        return true;
    };
    let judged: Vec<[f64; 3]> = pts
        .iter()
        .copied()
        .filter(|&p| wall_residual(t, p).abs() < WALL_BAND || wall_residual(&given, p).abs() < WALL_BAND)
        .collect();
    // Residuals capped at the band: a point the other axis explains and this
    // one does not counts as one band's miss, not more.
    let cost = |t: &Params| -> f64 {
        judged
            .iter()
            .map(|&p| (wall_residual(t, p).abs().min(WALL_BAND) / WALL_NOISE).powi(2))
            .sum()
    };
    cost(&given) - cost(t) > 4.0 * (judged.len().max(2) as f64).ln()
}

/// The points of one view's `wall` on the camera's side of the axis. A
/// camera that looks over the rim sees the far side's *inner* wall too, a
/// wall's thickness inside the outer one: fitted as wall, it tilted an exact
/// frame by 1–4° toward it (the information criterion agreed, since the tilt
/// does bring those points nearer a wall). The outer wall faces the camera
/// (its radial direction has a positive component along the camera's
/// horizontal direction), the far inner wall faces away. The camera's
/// horizontal direction is the mean radial direction of everything the view
/// saw (`seen`, the handle's side included: the wall alone, without that
/// side, would name a side even for the whole surface), which the far side
/// only shortens. A cloud with no one camera (the whole surface: the mean
/// nearly cancels) keeps its wall whole.
fn outer_side(wall: &[Vec3], seen: &[Vec3]) -> Vec<Vec3> {
    let radial = |p: &Vec3| Vec3::new(p.x, p.y, 0.0).normalize_or_zero();
    let mean = seen.iter().map(radial).sum::<Vec3>() / seen.len().max(1) as Real;
    if mean.length() < FACING_MIN {
        return wall.to_vec();
    }
    let toward = mean.normalize();
    wall.iter()
        .copied()
        .filter(|p| radial(p).dot(toward) > 0.0)
        .collect()
}

/// Shortest mean radial direction (of unit vectors) that names a camera side.
const FACING_MIN: Real = 0.3;

/// The refitted body-axis frame in the given frame (identity when the wall
/// shows too little, or the fit would move it implausibly far). `wall`:
/// points outside the handle's sector and above the bottom; `seen`: every
/// point of the cloud (for the camera's side, [`outer_side`]).
pub(crate) fn body_axis(wall: &[Vec3], seen: &[Vec3]) -> Pose {
    let wall = outer_side(wall, seen);
    let stride = wall.len().div_ceil(MAX_WALL_POINTS).max(1);
    let pts: Vec<[f64; 3]> = wall
        .iter()
        .step_by(stride)
        .map(|p| [p.x as f64, p.y as f64, p.z as f64])
        .collect();
    if pts.len() < 40 {
        return Pose::IDENTITY;
    }
    // Start: the given axis, the radius a line in the height fitted to the
    // outer envelope (points below it by more than the band are the inner
    // wall, seen over the rim).
    let zr: Vec<(f64, f64)> = pts.iter().map(|p| (p[2], p[0].hypot(p[1]))).collect();
    let (a, b) = fit_line(&zr);
    let outer: Vec<(f64, f64)> = zr
        .iter()
        .copied()
        .filter(|&(z, r)| r - (a + b * z) > -WALL_BAND)
        .collect();
    let (a, b) = fit_line(&outer);
    let start = [0.0, 0.0, 0.0, 0.0, a, b, 0.0];
    let Some(t) = fit_in_band(&pts, start, 0..NP) else {
        return Pose::IDENTITY;
    };
    let tilt = t[2].hypot(t[3]).atan().to_degrees();
    let offset = t[0].hypot(t[1]);
    if tilt > MAX_TILT_DEG || offset > MAX_OFFSET {
        return Pose::IDENTITY;
    }
    if !moving_explains_the_wall(&pts, start, &t) {
        return Pose::IDENTITY;
    }

    let u = axis_dir(&t);
    let dir = Vec3::new(u[0] as Real, u[1] as Real, u[2] as Real);
    pose(
        Rot::from_rotation_arc(Vec3::Z, dir),
        Vec3::new(t[0] as Real, t[1] as Real, 0.0),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{geodesic_deg, so3_exp};

    /// The refit of a cloud that is all wall.
    fn body_axis_of(wall: &[Vec3]) -> Pose {
        body_axis(wall, wall)
    }

    /// Points on a tapered wall (one quarter of its circumference, as one view
    /// shows it) about an axis through `o` along `dir`.
    fn quarter_wall(o: Vec3, dir: Vec3) -> Vec<Vec3> {
        let rot = Rot::from_rotation_arc(Vec3::Z, dir);
        let mut out = Vec::new();
        for i in 0..30 {
            for k in 0..20 {
                let a = 2.0 + i as Real * (std::f32::consts::FRAC_PI_2 / 29.0);
                let h = 0.01 + 0.004 * k as Real;
                let r = 0.04 + 0.1 * h;
                out.push(o + rot * Vec3::new(r * a.cos(), r * a.sin(), h));
            }
        }
        out
    }

    #[test]
    fn an_exact_frame_stays_put() {
        let f = body_axis_of(&quarter_wall(Vec3::ZERO, Vec3::Z));
        assert!(f.translation.length() < 1e-4, "{f:?}");
        assert!(geodesic_deg(f.rotation, Rot::IDENTITY) < 0.1, "{f:?}");
    }

    /// [`quarter_wall`] with 1 mm of Gaussian noise along the radius.
    fn noisy(wall: Vec<Vec3>, seed: u64) -> Vec<Vec3> {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, 0.001).unwrap();
        wall.into_iter()
            .map(|p| {
                let radial = Vec3::new(p.x, p.y, 0.0).normalize();
                p + radial * noise.sample(&mut rng)
            })
            .collect()
    }

    #[test]
    fn an_exact_frame_seen_with_noise_is_not_moved_toward_the_noise() {
        for seed in 0..8 {
            let f = body_axis_of(&noisy(quarter_wall(Vec3::ZERO, Vec3::Z), seed));
            assert_eq!(f, Pose::IDENTITY, "seed {seed}");
        }
    }

    /// [`quarter_wall`] (its camera looks along azimuth ≈ 160°) and what that
    /// camera sees over the rim: the far side's inner wall, `wall` m inside
    /// the outer one, on the top quarter of the height.
    fn with_far_inner_wall(wall: Real) -> Vec<Vec3> {
        let mut out = quarter_wall(Vec3::ZERO, Vec3::Z);
        for i in 0..24 {
            for k in 0..6 {
                let a = 2.8 + std::f32::consts::PI + (i as Real - 11.5) * 0.06;
                let h = 0.066 + 0.004 * k as Real;
                let r = 0.04 + 0.1 * h - wall;
                out.push(Vec3::new(r * a.cos(), r * a.sin(), h));
            }
        }
        out
    }

    #[test]
    fn the_far_inner_wall_seen_over_the_rim_does_not_move_an_exact_frame() {
        for wall in [0.003, 0.004, 0.005] {
            for seed in 0..8 {
                let f = body_axis_of(&noisy(with_far_inner_wall(wall), seed));
                assert_eq!(f, Pose::IDENTITY, "wall {wall} seed {seed}");
            }
        }
    }

    #[test]
    fn the_outer_side_is_the_camera_side() {
        let view = with_far_inner_wall(0.004);
        let kept = outer_side(&view, &view);
        assert_eq!(
            kept.len(),
            quarter_wall(Vec3::ZERO, Vec3::Z).len(),
            "the far inner wall is dropped, the outer kept"
        );
        // The whole surface (no one camera): nothing is dropped.
        let all: Vec<Vec3> = (0..64)
            .map(|i| {
                let a = i as Real * std::f32::consts::TAU / 64.0;
                Vec3::new(0.04 * a.cos(), 0.04 * a.sin(), 0.05)
            })
            .collect();
        assert_eq!(outer_side(&all, &all).len(), all.len());
    }

    #[test]
    fn a_tilted_and_shifted_axis_is_found_through_the_noise() {
        let dir = so3_exp(Vec3::new(0.05, -0.06, 0.0)) * Vec3::Z;
        let o = Vec3::new(0.004, -0.003, 0.0);
        let f = body_axis_of(&noisy(quarter_wall(o, dir), 1));
        let found = f.rotation * Vec3::Z;
        assert!(found.angle_between(dir).to_degrees() < 2.0, "{found} vs {dir}");
    }

    #[test]
    fn a_tilted_and_shifted_axis_is_found() {
        let dir = so3_exp(Vec3::new(0.05, -0.06, 0.0)) * Vec3::Z;
        let o = Vec3::new(0.004, -0.003, 0.0);
        let f = body_axis_of(&quarter_wall(o, dir));
        let found = f.rotation * Vec3::Z;
        assert!(found.angle_between(dir).to_degrees() < 1.0, "{found} vs {dir}");
        // The axis line passes within a millimetre of `o` (its origin may
        // slide along the axis).
        let off = (f.translation - o) - dir * (f.translation - o).dot(dir);
        assert!(off.length() < 0.001, "{off}");
    }
}
