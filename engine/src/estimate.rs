//! Estimating a mug frame from its cloud alone (DESIGN §3), for requests that
//! withhold the mug's pose.
//!
//! 1. **Body axis**: the direction along which the cloud, projected on the
//!    perpendicular plane, is best fitted by a circle (algebraic Kåsa fit with
//!    the handle's points trimmed as outliers), searched on a Fibonacci sphere
//!    and refined around the best direction — or, when the cloud holds a
//!    large plane it lies behind (the bottom, seen from below), that plane's
//!    normal, if the cloud's profile about it is thinner than about the
//!    circle's axis, both refined for thinness.
//! 2. **Axis sign**: the bottom is closed, the top open — points near the axis
//!    lie at the bottom end only, and the inner face of the wall is seen
//!    through the opening, so its points crowd toward the top. A view level
//!    with the mug shows neither; then +z is the axis's upward (world +z) end,
//!    as a mug standing or held is most often upright.
//! 3. **Handle direction** (+x): the mean radial direction of the points well
//!    outside the body, whose radius is fitted as a line in the height (walls
//!    narrow or flare).
//! 4. **Origin**: on the axis, at the lowest projection (the bottom's centre).
//! 5. **Axis refit**: the wall outside the handle's side refits the axis
//!    (`completion::refit`, the unknown-mug model's own Gauss–Newton fit with
//!    its information-criterion test): one view shows a quarter of the wall,
//!    and the circle of step 1 sat about 5 mm off the axis (median).
//! 6. **Handle direction again**, about the refitted axis: an axis off by
//!    millimetres made body points stand out on one side and pulled the
//!    handle's direction by up to 30°.
//! 7. **Axis sign again**, about the refitted axis: step 2's evidence (points
//!    near the axis, points inside the wall) is read about step 1's circle,
//!    which sits millimetres off the axis on one view, so outer-wall points
//!    on one side stood "inside the wall" by more than its 3 mm and voted for
//!    an end at random. On 342 single views of training mugs, up and down
//!    came out the wrong way round in 38 before this step, 20 after — nearly
//!    all of them views within 15° of level, which show neither end.
//!
//! The estimate's accuracy on the shipped mugs is measured by a test and
//! reported in the README.

use crate::geometry::{Pose, Real, Vec3, rot_from_axes};

/// Why no frame could be estimated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EstimateError {
    #[error("the cloud has {0} points; pose estimation needs at least 64")]
    TooFewPoints(usize),
    #[error("no handle found: {0}")]
    NoHandle(String),
}

/// Circle fit of 2-D points: (centre, radius, rms residual).
pub(crate) fn fit_circle(p: &[(f64, f64)]) -> Option<((f64, f64), f64, f64)> {
    // Kåsa: minimise Σ (x² + y² + D x + E y + F)², a 3×3 linear system.
    let (mut sxx, mut sxy, mut syy, mut sx, mut sy, n) = (0.0, 0.0, 0.0, 0.0, 0.0, p.len() as f64);
    let (mut sxz, mut syz, mut sz) = (0.0, 0.0, 0.0);
    for &(x, y) in p {
        let z = x * x + y * y;
        sxx += x * x;
        sxy += x * y;
        syy += y * y;
        sx += x;
        sy += y;
        sxz += x * z;
        syz += y * z;
        sz += z;
    }
    let a = [[sxx, sxy, sx], [sxy, syy, sy], [sx, sy, n]];
    let b = [-sxz, -syz, -sz];
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    if d.abs() < 1e-30 {
        return None;
    }
    let solve = |k: usize| {
        let mut m = a;
        for (i, row) in m.iter_mut().enumerate() {
            row[k] = b[i];
        }
        det(m) / d
    };
    let (dd, ee, ff) = (solve(0), solve(1), solve(2));
    let c = (-dd / 2.0, -ee / 2.0);
    let r2 = c.0 * c.0 + c.1 * c.1 - ff;
    if r2 <= 0.0 {
        return None;
    }
    let r = r2.sqrt();
    let rms = (p
        .iter()
        .map(|&(x, y)| ((x - c.0).hypot(y - c.1) - r).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    Some((c, r, rms))
}

/// An orthonormal basis (u, v) of the plane perpendicular to `axis`.
fn basis(axis: Vec3) -> (Vec3, Vec3) {
    let u = axis.any_orthonormal_vector();
    (u, axis.cross(u))
}

/// Trimmed circle fit of the cloud seen along `axis`: fit, drop the 20 % of
/// points farthest from the circle (the handle), fit again.
fn axis_score(points: &[Vec3], axis: Vec3) -> Option<((f64, f64), f64, f64)> {
    let (u, v) = basis(axis);
    let p2: Vec<(f64, f64)> = points
        .iter()
        .map(|p| (p.dot(u) as f64, p.dot(v) as f64))
        .collect();
    let (c, r, _) = fit_circle(&p2)?;
    let mut res: Vec<(f64, (f64, f64))> = p2
        .iter()
        .map(|&q| (((q.0 - c.0).hypot(q.1 - c.1) - r).abs(), q))
        .collect();
    res.sort_by(|a, b| a.0.total_cmp(&b.0));
    let keep: Vec<(f64, f64)> = res[..res.len() * 4 / 5].iter().map(|x| x.1).collect();
    fit_circle(&keep)
}

/// Unit vectors spread over a hemisphere (Fibonacci lattice).
fn hemisphere(n: usize) -> Vec<Vec3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - i as f64 / n as f64;
            let r = (1.0 - z * z).sqrt();
            let t = golden * i as f64;
            Vec3::new((r * t.cos()) as Real, (r * t.sin()) as Real, z as Real)
        })
        .collect()
}

/// Which end of the body is its bottom, from the points other than the
/// handle's, as (height along the provisional axis, distance from it):
/// `Some(true)` when the bottom is at the low end, `None` when the view cannot
/// tell (a camera level with the mug sees neither the bottom nor the inside).
///
/// - The bottom is a closed disk: points near the axis (within half the
///   radius) lie at the bottom end — its underside seen from below, or the
///   inner bottom seen over the rim. They decide when they sit at one end.
/// - Otherwise, points inside the wall (closer to the axis than the body's
///   outer radius at their height by more than 3 mm, not near the axis) are
///   its inner face, seen through the opening: they crowd toward the top.
fn bottom_is_low(hr: &[(f64, f64, Vec3)], a: f64, b: f64, threshold: f64, radius: f64) -> Option<bool> {
    let body: Vec<(f64, f64)> = hr
        .iter()
        .filter(|x| x.1 - (a + b * x.0) <= threshold)
        .map(|x| (x.0, x.1))
        .collect();
    let (lo, hi) = body.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), x| {
        (l.min(x.0), h.max(x.0))
    });
    let span = hi - lo;
    if body.len() < 16 || span <= 0.0 {
        return None;
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let near: Vec<f64> = body.iter().filter(|x| x.1 < 0.5 * radius).map(|x| x.0).collect();
    if near.len() >= 10 {
        let f = (mean(&near) - lo) / span;
        if f < 0.3 {
            return Some(true);
        }
        if f > 0.7 {
            return Some(false);
        }
    }
    // The body's outer radius per 4 mm of height: the second-largest distance.
    const BIN: f64 = 0.004;
    let bins = (span / BIN).floor() as usize + 1;
    let mut top2 = vec![(0.0f64, 0.0f64); bins];
    for &(h, r) in &body {
        let t = &mut top2[(((h - lo) / BIN) as usize).min(bins - 1)];
        if r > t.0 {
            *t = (r, t.0);
        } else if r > t.1 {
            t.1 = r;
        }
    }
    let inner: Vec<f64> = body
        .iter()
        .filter(|&&(h, r)| {
            let outer = top2[(((h - lo) / BIN) as usize).min(bins - 1)].1;
            r >= 0.5 * radius && r < outer - 0.003
        })
        .map(|x| x.0)
        .collect();
    (inner.len() >= 10).then(|| (mean(&inner) - lo) / span > 0.5)
}

/// The best direction of a 600-direction hemisphere for `score` (the first
/// of equals).
fn best_of_lattice(score: &dyn Fn(Vec3) -> f64) -> Vec3 {
    hemisphere(600)
        .into_iter()
        .map(|a| (score(a), a))
        .min_by(|x, y| x.0.total_cmp(&y.0))
        .expect("non-empty lattice")
        .1
}

/// Local search around `axis`: per round, a 7 × 7 grid of directions
/// `spread` apart, keeping the one `score` likes best.
fn refine(mut axis: Vec3, spreads: [Real; 3], score: &dyn Fn(Vec3) -> f64) -> Vec3 {
    for spread in spreads {
        let (u, v) = basis(axis);
        let mut cands = vec![axis];
        for i in -3..=3 {
            for j in -3..=3 {
                cands.push((axis + u * (i as Real * spread) + v * (j as Real * spread)).normalize());
            }
        }
        axis = cands
            .into_iter()
            .map(|a| (score(a), a))
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .expect("non-empty")
            .1;
    }
    axis
}

/// Occupied 2 mm cells of the cloud's profile (height along `axis`, distance
/// from it) per point: about the true axis a solid of revolution's points
/// collapse onto its profile curve, about any other they smear out.
fn profile_cells(points: &[Vec3], axis: Vec3) -> f64 {
    let Some(((cu, cv), _, _)) = axis_score(points, axis) else {
        return f64::INFINITY;
    };
    let (u, v) = basis(axis);
    let centre = u * cu as Real + v * cv as Real;
    let cells: std::collections::HashSet<(i32, i32)> = points
        .iter()
        .map(|p| {
            let q = *p - centre;
            let h = q.dot(axis);
            let r = (q - axis * h).length();
            ((h / 0.002).floor() as i32, (r / 0.002).floor() as i32)
        })
        .collect();
    cells.len() as f64 / points.len() as f64
}

/// The plane holding the most points (within [`PLANE_BAND`]), as (normal, a
/// point on it), when it holds at least a fifth of them: deterministic
/// triples of evenly spaced points stand for RANSAC's random ones.
fn largest_plane(points: &[Vec3]) -> Option<(Vec3, Vec3)> {
    let n = points.len();
    let third = n / 3;
    let mut best: Option<(usize, Vec3, Vec3)> = None;
    for i in (0..third).step_by((third / 170).max(1)) {
        let (a, b, c) = (points[i], points[i + third], points[i + 2 * third]);
        let normal = (b - a).cross(c - a).normalize_or_zero();
        if normal == Vec3::ZERO {
            continue;
        }
        let inliers = points
            .iter()
            .filter(|p| normal.dot(**p - a).abs() < PLANE_BAND)
            .count();
        if best.is_none_or(|(k, _, _)| inliers > k) {
            best = Some((inliers, normal, a));
        }
    }
    best.filter(|(k, _, _)| *k * 5 >= n)
        .map(|(_, normal, a)| (normal, a))
}

/// The normal of [`largest_plane`] when the cloud lies on one side of it, as
/// of a bottom: a plane through the cloud is no face of the mug's outside.
fn dominant_plane_normal(points: &[Vec3]) -> Option<Vec3> {
    let (normal, a) = largest_plane(points)?;
    let mut depth: Vec<Real> = points.iter().map(|p| normal.dot(*p - a)).collect();
    depth.sort_by(Real::total_cmp);
    // The few percent farthest on either side may be noise or flying pixels.
    let k = depth.len() / 50;
    let thin_side = (-depth[k]).min(depth[depth.len() - 1 - k]);
    (thin_side <= MAX_PLANE_OVERHANG).then_some(normal)
}

/// Points within this distance (m) of a plane are on it.
const PLANE_BAND: Real = 0.0015;
/// How far (m) the cloud may reach through a plane, beyond its few
/// farthest points, for the plane to count as a face of its outside.
const MAX_PLANE_OVERHANG: Real = 0.003;

/// The cloud's centroid, and at most 512 of its points, evenly strided and
/// taken about it: what the axis search works on.
fn working_points(cloud: &[Vec3]) -> (Vec3, Vec<Vec3>) {
    let centroid = cloud.iter().copied().sum::<Vec3>() / cloud.len() as Real;
    let stride = (cloud.len() / 512).max(1);
    (
        centroid,
        cloud.iter().step_by(stride).map(|p| *p - centroid).collect(),
    )
}

/// The three rounds' spreads (rad) of [`refine`] for the circle's score and
/// for the profile's thinness.
const CIRCLE_SPREADS: [Real; 3] = [0.08, 0.02, 0.005];
const THIN_SPREADS: [Real; 3] = [0.04, 0.01, 0.0025];

/// Estimate the world pose of the mug frame from a world-frame cloud.
pub fn estimate_mug_pose(cloud: &[Vec3]) -> Result<Pose, EstimateError> {
    let (coarse, radius) = coarse_mug_pose(cloud)?;
    Ok(refined(cloud, &coarse, radius))
}

/// [`estimate_mug_pose`] without steps 5–6, for a dense noise-free sample of
/// a mug's whole surface (a mesh being imported): round the whole wall the
/// circle of step 1 is already accurate, while the wall refit, meeting the
/// inner wall and the rim's faces among the outer wall's points, leaned by up
/// to 4° on some mugs (one import then lost its handle's opening).
pub fn estimate_mug_pose_of_surface(cloud: &[Vec3]) -> Result<Pose, EstimateError> {
    Ok(coarse_mug_pose(cloud)?.0)
}

/// Steps 5 and 6: the body axis refitted to the wall about the first
/// estimate (`completion::refit`, the unknown-mug model's own refit), then the
/// handle's direction found again about that axis. On one camera's view the
/// circle fit of step 1 sees a quarter of the wall and puts the axis about
/// 5 mm off (median); body points then stand out of the body line on one
/// side and pull the handle's direction by up to 30°.
fn refined(cloud: &[Vec3], coarse: &Pose, radius: f64) -> Pose {
    let local: Vec<Vec3> = cloud.iter().map(|p| coarse.inverse_transform_point(*p)).collect();
    let wall: Vec<Vec3> = local
        .iter()
        .copied()
        .filter(|p| !crate::completion::in_handle_sector(p) && p.z > crate::completion::WALL_ABOVE)
        .collect();
    let axis = crate::completion::refit::body_axis(&wall, &local);
    let frame = crate::geometry::compose(coarse, &axis);
    let hr: Vec<(f64, f64, Vec3)> = local
        .iter()
        .map(|p| {
            let q = axis.inverse_transform_point(*p);
            (q.z as f64, q.x.hypot(q.y) as f64, Vec3::new(q.x, q.y, 0.0))
        })
        .collect();
    match handle_direction(&hr, radius) {
        Ok(h) => {
            let turned = crate::geometry::compose(
                &frame,
                &crate::geometry::pose(
                    crate::geometry::Rot::from_rotation_z(h.x.y.atan2(h.x.x)),
                    Vec3::ZERO,
                ),
            );
            // Step 7: up and down decided again about the refitted axis (see
            // the module's notes); the other way round, the origin moves to
            // the other end.
            if bottom_is_low(&hr, h.a, h.b, h.threshold, radius) != Some(false) {
                return turned;
            }
            let top = hr.iter().map(|x| x.0).fold(f64::NEG_INFINITY, f64::max) as Real;
            crate::geometry::compose(
                &turned,
                &crate::geometry::pose(
                    crate::geometry::Rot::from_rotation_x(std::f32::consts::PI),
                    Vec3::new(0.0, 0.0, top),
                ),
            )
        }
        Err(_) => frame,
    }
}

/// Steps 1–4: the first estimate, and the body's fitted radius (m).
fn coarse_mug_pose(cloud: &[Vec3]) -> Result<(Pose, f64), EstimateError> {
    if cloud.len() < 64 {
        return Err(EstimateError::TooFewPoints(cloud.len()));
    }
    let (centroid, pts) = working_points(cloud);
    // 1. Coarse search, then three rounds of local refinement.
    let score = |a: Vec3| axis_score(&pts, a).map_or(f64::INFINITY, |s| s.2);
    let circle_axis = refine(best_of_lattice(&score), CIRCLE_SPREADS, &score);
    // A view from below is mostly the bottom's flat underside: a filled disk
    // fits no circle, and the circle search settles across the axis. The
    // largest plane of the cloud that the cloud lies behind offers its normal
    // as a second candidate; the one about which the cloud's profile is
    // thinner wins (the circle on a tie): about its own axis a solid of
    // revolution collapses onto its profile curve. Both are judged refined
    // for thinness: judged as fitted, the circle's axis lost to the normal of
    // a strip of wall that the refinement had thinned (on views of training
    // mugs, `gross_errors_diagnostic`).
    let thin = |a: Vec3| profile_cells(&pts, a);
    let best = match dominant_plane_normal(&pts) {
        Some(n) => {
            let plane_axis = refine(n, THIN_SPREADS, &thin);
            let circle_thinned = refine(circle_axis, THIN_SPREADS, &thin);
            if thin(plane_axis) < thin(circle_thinned) {
                plane_axis
            } else {
                circle_axis
            }
        }
        None => circle_axis,
    };
    let axis = best;
    let ((cu, cv), radius, _) =
        axis_score(&pts, axis).ok_or_else(|| EstimateError::NoHandle("degenerate fit".into()))?;
    let (u, v) = basis(axis);
    let centre_line = u * cu as Real + v * cv as Real;
    // 2. The axis's sign is decided below, once the handle's points are known.
    // 3. Handle: points clearly outside the body. Walls may narrow or flare,
    //    so the body's radius is a line in the height, fitted to the points and
    //    refitted without the farthest fifth (the handle); a point stands out
    //    when it lies beyond that line by more than the wall's spread + 5 mm.
    //    Every point takes part here (the handle is a few percent of them);
    //    the axis search above uses at most 512.
    let hr: Vec<(f64, f64, Vec3)> = cloud
        .iter()
        .map(|p| {
            let q = (*p - centroid) - centre_line;
            let h = q.dot(axis);
            let r = q - axis * h;
            (h as f64, r.length() as f64, r)
        })
        .collect();
    let HandleDirection { x, a, b, threshold } = handle_direction(&hr, radius)?;
    let axis = if bottom_is_low(&hr, a, b, threshold, radius).unwrap_or(axis.z >= 0.0) {
        axis
    } else {
        -axis
    };
    let y = axis.cross(x);
    // 4. Origin at the bottom's centre.
    let bottom = pts
        .iter()
        .map(|p| (*p - centre_line).dot(axis))
        .fold(Real::INFINITY, Real::min);
    let origin = centroid + centre_line - axis * centre_line.dot(axis) + axis * bottom;
    Ok((Pose::from_parts(origin, rot_from_axes(x, y, axis)), radius))
}

/// The handle's side found from the cloud's points about an axis.
struct HandleDirection {
    /// Unit radial direction of the handle (⟂ the axis).
    x: Vec3,
    /// The body's radius as a line in the height, r = a + b·h.
    a: f64,
    b: f64,
    /// How far out of that line a point stands to count as handle (m).
    threshold: f64,
}

/// Step 3: the handle's direction from every point's (height along the axis,
/// distance from it, radial vector); `radius` is the body's fitted radius.
fn handle_direction(hr: &[(f64, f64, Vec3)], radius: f64) -> Result<HandleDirection, EstimateError> {
    let fit_line = |v: &[&(f64, f64, Vec3)]| -> (f64, f64) {
        let n = v.len().max(1) as f64;
        let (mh, mr) = (
            v.iter().map(|x| x.0).sum::<f64>() / n,
            v.iter().map(|x| x.1).sum::<f64>() / n,
        );
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for x in v {
            sxy += (x.0 - mh) * (x.1 - mr);
            sxx += (x.0 - mh) * (x.0 - mh);
        }
        let b = if sxx > 1e-12 { sxy / sxx } else { 0.0 };
        (mr - b * mh, b)
    };
    // The walls only: the bottom's points (radius 0 to R) are no body radius.
    let all: Vec<&(f64, f64, Vec3)> = hr.iter().filter(|x| x.1 > 0.6 * radius).collect();
    if all.len() < 16 {
        return Err(EstimateError::NoHandle(format!(
            "only {} points on the walls of a body of radius {:.1} mm",
            all.len(),
            radius * 1e3
        )));
    }
    let (a0, b0) = fit_line(&all);
    let mut by_res: Vec<(f64, &(f64, f64, Vec3))> = all.iter().map(|x| (x.1 - (a0 + b0 * x.0), *x)).collect();
    by_res.sort_by(|p, q| p.0.total_cmp(&q.0));
    let body: Vec<&(f64, f64, Vec3)> = by_res[..by_res.len() * 4 / 5].iter().map(|x| x.1).collect();
    let (a, b) = fit_line(&body);
    let mut res: Vec<f64> = body.iter().map(|x| x.1 - (a + b * x.0)).collect();
    res.sort_by(f64::total_cmp);
    let spread = res[res.len() * 9 / 10] - res[res.len() / 10];
    let threshold = spread + 0.005;
    // Each point outside, with how far out it stands.
    let outside: Vec<(Vec3, f64)> = hr
        .iter()
        .map(|x| (x.2, x.1 - (a + b * x.0)))
        .filter(|x| x.1 > threshold)
        .collect();
    if outside.len() < 5 {
        let farthest = hr
            .iter()
            .map(|x| x.1 - (a + b * x.0))
            .fold(f64::NEG_INFINITY, f64::max);
        return Err(EstimateError::NoHandle(format!(
            "{} points stand more than {:.1} mm out of a body of radius {:.1} mm (the farthest {:.1} mm)",
            outside.len(),
            threshold * 1e3,
            radius * 1e3,
            farthest * 1e3
        )));
    }
    // The handle's direction: its points' mean radial direction, weighted by
    // how far out they stand — the handle's loop stands out by centimetres,
    // a stray point of a poorly fitted wall by millimetres.
    let x = outside
        .iter()
        .map(|(r, excess)| r.normalize_or_zero() * (excess * excess) as Real)
        .sum::<Vec3>()
        .normalize();
    Ok(HandleDirection { x, a, b, threshold })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_circle_fit_recovers_centre_and_radius() {
        let p: Vec<(f64, f64)> = (0..50)
            .map(|i| {
                let a = i as f64 * 0.3;
                (1.0 + 2.0 * a.cos(), -0.5 + 2.0 * a.sin())
            })
            .collect();
        let (c, r, rms) = fit_circle(&p).unwrap();
        assert!((c.0 - 1.0).abs() < 1e-9 && (c.1 + 0.5).abs() < 1e-9 && (r - 2.0).abs() < 1e-9 && rms < 1e-9);
    }

    /// A bottom is a face the rest of the cloud lies behind: a disk with a
    /// wall rising from it offers its normal, the same disk with the wall
    /// running through it does not.
    #[test]
    fn a_plane_offers_its_normal_only_when_the_cloud_lies_behind_it() {
        // Three equal thirds, each a third of the disk then a third of the
        // wall, so that the plane search's triples (one point per third) meet
        // on the disk.
        let cloud = |z0: Real| -> Vec<Vec3> {
            (0..3)
                .flat_map(|third| {
                    let disk = (0..100).map(move |i| {
                        let k = (3 * i + third) as Real;
                        let (r, a) = (0.04 * (k + 0.5) / 300.0, k * 2.399);
                        Vec3::new(r * a.cos(), r * a.sin(), 0.0)
                    });
                    let wall = (0..133).map(move |i| {
                        let k = (3 * i + third) as Real;
                        Vec3::new(
                            0.04 * (k * 0.37).cos(),
                            0.04 * (k * 0.37).sin(),
                            z0 + 0.08 * (k + 0.5) / 399.0,
                        )
                    });
                    disk.chain(wall)
                })
                .collect()
        };
        let n = dominant_plane_normal(&cloud(0.0)).expect("the bottom of a cup");
        assert!(n.z.abs() > 0.99, "normal {n:?}");
        assert_eq!(dominant_plane_normal(&cloud(-0.04)), None);
    }

    #[test]
    fn too_few_points_is_an_error() {
        assert!(matches!(
            estimate_mug_pose(&[Vec3::ZERO; 10]),
            Err(EstimateError::TooFewPoints(10))
        ));
    }

    /// A diagnostic, not a check: the estimator's gross errors on one view of
    /// training mugs, with the circle fit and profile about the chosen and the
    /// true axis. `cargo nextest run -p lhgd-engine --lib --run-ignored only
    /// -E 'test(gross_errors)' --no-capture`
    #[test]
    #[ignore]
    fn gross_errors_diagnostic() {
        use crate::geometry::{geodesic_deg, pose, random_rotation};
        use crate::scene::AssetLibrary;
        use crate::scene::mug::MugSplit;
        use crate::scene::sensor::random_eye;
        use rand::{RngExt, SeedableRng};
        let lib = AssetLibrary::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../assets"
        )))
        .unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (mut n, mut across, mut swapped, mut refused, mut off) = (0, 0, 0, 0, 0);
        let mut errors: Vec<Real> = Vec::new();
        for mug in lib.split(MugSplit::Train).take(200) {
            for _ in 0..2 {
                let truth = pose(
                    random_rotation(&mut rng),
                    Vec3::new(rng.random_range(-0.5..0.5), 0.3, 0.2),
                );
                let eye = random_eye(mug.rays.centre(), (0.4, 1.0), &mut rng);
                let Ok(local) = mug.rays.view_points(eye, 1024, &mut rng) else {
                    continue;
                };
                let cloud: Vec<Vec3> = local
                    .into_iter()
                    .map(|p| {
                        let e = Vec3::new(
                            rng.random_range(-0.001..=0.001),
                            rng.random_range(-0.001..=0.001),
                            rng.random_range(-0.001..=0.001),
                        );
                        truth.transform_point(p + e)
                    })
                    .collect();
                n += 1;
                let (_, pts) = working_points(&cloud);
                let true_axis = truth.rotation * Vec3::Z;
                let elev = (eye - mug.rays.centre()).normalize().z.asin().to_degrees();
                let score = |a: Vec3| axis_score(&pts, a).map_or(f64::INFINITY, |s| s.2);
                let thin = |a: Vec3| profile_cells(&pts, a);
                let err = |a: Vec3| {
                    let d = a.angle_between(true_axis).to_degrees();
                    d.min(180.0 - d)
                };
                let circle = refine(best_of_lattice(&score), CIRCLE_SPREADS, &score);
                if let Some(nrm) = dominant_plane_normal(&pts) {
                    let plane = refine(nrm, THIN_SPREADS, &thin);
                    println!(
                        "PLANE plane {:.0}° cells {:.3} rms {:.1} | circle {:.0}° cells {:.3} rms {:.1}",
                        err(plane),
                        thin(plane),
                        score(plane) * 1e3,
                        err(circle),
                        thin(circle),
                        score(circle) * 1e3
                    );
                }
                let describe = |a: Vec3| {
                    let s = axis_score(&pts, a);
                    format!(
                        "R {:.1} mm rms {:.2} mm cells {:.3}",
                        s.map_or(f64::NAN, |s| s.1 * 1e3),
                        s.map_or(f64::NAN, |s| s.2 * 1e3),
                        thin(a)
                    )
                };
                match estimate_mug_pose(&cloud) {
                    Err(e) => {
                        refused += 1;
                        println!("REFUSED elev {elev:.0}° {e}; true axis: {}", describe(true_axis));
                    }
                    Ok(est) => {
                        let a = (est.rotation * Vec3::Z).angle_between(true_axis).to_degrees();
                        let g = geodesic_deg(est.rotation, truth.rotation);
                        errors.push(g);
                        if a > 45.0 && a < 135.0 {
                            across += 1;
                            println!(
                                "ACROSS elev {elev:.0}° axis {a:.0}°: chosen {} | true {} | plane {} | circle {:.0}° {}",
                                describe(est.rotation * Vec3::Z),
                                describe(true_axis),
                                largest_plane(&pts).map_or("none".to_string(), |(nrm, a)| {
                                    let inl: Vec<Vec3> = pts
                                        .iter()
                                        .copied()
                                        .filter(|q| nrm.dot(*q - a).abs() < PLANE_BAND)
                                        .collect();
                                    let depth: Vec<Real> = pts.iter().map(|q| nrm.dot(*q - a)).collect();
                                    format!(
                                        "taken {} inliers {} of {} normal·true {:.2} depth {:.0}..{:.0} mm",
                                        dominant_plane_normal(&pts).is_some(),
                                        inl.len(),
                                        pts.len(),
                                        nrm.dot(true_axis),
                                        depth.iter().copied().fold(Real::INFINITY, Real::min) * 1e3,
                                        depth.iter().copied().fold(Real::NEG_INFINITY, Real::max) * 1e3
                                    )
                                }),
                                err(circle),
                                describe(circle)
                            );
                        } else if a >= 135.0 {
                            swapped += 1;
                        } else if g > 20.0 {
                            off += 1;
                            println!("OFF elev {elev:.0}° axis {a:.1}° total {g:.0}°");
                        }
                    }
                }
            }
        }
        errors.sort_by(|a, b| a.total_cmp(b));
        println!(
            "{n} views: refused {refused}, axis across {across}, swapped {swapped}, other > 20° {off}; median {:.2}°, p75 {:.2}°",
            errors[errors.len() / 2],
            errors[errors.len() * 3 / 4]
        );
    }
}
