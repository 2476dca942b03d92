//! Estimating a mug frame from its cloud alone (DESIGN §3), for requests that
//! withhold the mug's pose.
//!
//! 1. **Body axis**: the direction along which the cloud, projected on the
//!    perpendicular plane, is best fitted by a circle (algebraic Kåsa fit with
//!    the handle's points trimmed as outliers), searched on a Fibonacci sphere
//!    and refined around the best direction.
//! 2. **Axis sign**: the bottom is closed, the top open — points near the axis
//!    lie at the bottom end only; +z points away from them.
//! 3. **Handle direction** (+x): the mean radial direction of the points well
//!    outside the body, whose radius is fitted as a line in the height (walls
//!    narrow or flare).
//! 4. **Origin**: on the axis, at the lowest projection (the bottom's centre).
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
fn fit_circle(p: &[(f64, f64)]) -> Option<((f64, f64), f64, f64)> {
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

/// Estimate the world pose of the mug frame from a world-frame cloud.
pub fn estimate_mug_pose(cloud: &[Vec3]) -> Result<Pose, EstimateError> {
    if cloud.len() < 64 {
        return Err(EstimateError::TooFewPoints(cloud.len()));
    }
    // Work around the centroid, on at most 512 evenly strided points.
    let centroid = cloud.iter().copied().sum::<Vec3>() / cloud.len() as Real;
    let stride = (cloud.len() / 512).max(1);
    let pts: Vec<Vec3> = cloud.iter().step_by(stride).map(|p| *p - centroid).collect();
    // 1. Coarse search, then two rounds of local refinement.
    let score = |a: Vec3| axis_score(&pts, a).map_or(f64::INFINITY, |s| s.2);
    let mut best = hemisphere(600)
        .into_iter()
        .map(|a| (score(a), a))
        .min_by(|x, y| x.0.total_cmp(&y.0))
        .expect("non-empty lattice")
        .1;
    for spread in [0.08, 0.02, 0.005] {
        let (u, v) = basis(best);
        let mut cands = vec![best];
        for i in -3..=3 {
            for j in -3..=3 {
                cands.push((best + u * (i as Real * spread) + v * (j as Real * spread)).normalize());
            }
        }
        best = cands
            .into_iter()
            .map(|a| (score(a), a))
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .expect("non-empty")
            .1;
    }
    let axis = best;
    let ((cu, cv), radius, _) =
        axis_score(&pts, axis).ok_or_else(|| EstimateError::NoHandle("degenerate fit".into()))?;
    let (u, v) = basis(axis);
    let centre_line = u * cu as Real + v * cv as Real;
    let radial = |p: Vec3| {
        let q = p - centre_line;
        q - axis * q.dot(axis)
    };
    // 2. Sign: the closed bottom holds the points near the axis.
    let near: Vec<Real> = pts
        .iter()
        .filter(|p| (radial(**p).length() as f64) < 0.5 * radius)
        .map(|p| p.dot(axis))
        .collect();
    let mean_h = pts.iter().map(|p| p.dot(axis)).sum::<Real>() / pts.len() as Real;
    let axis = if !near.is_empty() && near.iter().sum::<Real>() / (near.len() as Real) > mean_h {
        -axis
    } else {
        axis
    };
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
    let outside: Vec<Vec3> = hr
        .iter()
        .filter(|x| x.1 - (a + b * x.0) > threshold)
        .map(|x| x.2)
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
    let x = (outside.iter().copied().sum::<Vec3>()).normalize();
    let y = axis.cross(x);
    // 4. Origin at the bottom's centre.
    let bottom = pts
        .iter()
        .map(|p| (*p - centre_line).dot(axis))
        .fold(Real::INFINITY, Real::min);
    let origin = centroid + centre_line - axis * centre_line.dot(axis) + axis * bottom;
    Ok(Pose::from_parts(origin, rot_from_axes(x, y, axis)))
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

    #[test]
    fn too_few_points_is_an_error() {
        assert!(matches!(
            estimate_mug_pose(&[Vec3::ZERO; 10]),
            Err(EstimateError::TooFewPoints(10))
        ));
    }
}
