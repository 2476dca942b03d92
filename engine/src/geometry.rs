//! The one math alias module: every crate of lhgd that does geometry uses these
//! types, so parry, rapier and our own code agree on precision and layout.
//!
//! Precision is `f32` (parry3d's default and what the network consumes). The
//! types are glam's, re-exported through parry3d 0.31 (which moved from
//! nalgebra to glam): `Vec3`, `Mat3`, `Rot` (a unit quaternion) and `Pose`
//! (rotation + translation, an element of SE(3)).
//!
//! On top of glam this module adds what no crate provides in the form the
//! paper needs: SO(3) exp/log stable near 0 *and* near π, the geodesic
//! interpolation λ(γ, R) = exp(γ log R) of the IGSO(3) diffusion (paper §IV-A),
//! geodesic distances in degrees, uniform random rotations from an injected
//! RNG, and the wire layout `[x, y, z, qw, qx, qy, qz]` (DESIGN §3).

use rand::{Rng, RngExt};

pub use parry3d::math::{Mat3, Pose3 as Pose, Real, Rot3 as Rot, Vec3};

/// Below this rotation angle (radians) exp/log use their Taylor expansions.
/// At f32 precision the closed forms lose all digits below ~1e-4 rad.
const SMALL_ANGLE: Real = 1e-4;

/// SO(3) exponential map: rotation vector ω (axis · angle, radians) → unit quaternion.
///
/// Stable for any |ω|; angles above π wrap naturally (exp is surjective).
pub fn so3_exp(omega: Vec3) -> Rot {
    let theta = omega.length();
    let half = 0.5 * theta;
    // sin(θ/2)/θ, with its Taylor series near 0: 1/2 − θ²/48.
    let k = if theta < SMALL_ANGLE {
        0.5 - theta * theta / 48.0
    } else {
        half.sin() / theta
    };
    let v = omega * k;
    Rot::from_xyzw(v.x, v.y, v.z, half.cos()).normalize()
}

/// SO(3) logarithm: unit quaternion → rotation vector ω with |ω| ∈ [0, π].
///
/// Uses `θ = 2·atan2(|v|, |w|)`, which stays accurate near π where the
/// `acos` of a trace loses half its digits. The quaternion sign is fixed so
/// that w ≥ 0 (q and −q are the same rotation). At exactly π the axis sign is
/// arbitrary; both answers are the same rotation.
pub fn so3_log(q: Rot) -> Vec3 {
    let q = if q.w < 0.0 { -q } else { q };
    let v = Vec3::new(q.x, q.y, q.z);
    let s = v.length();
    let theta = 2.0 * s.atan2(q.w);
    // θ / sin(θ/2), which tends to 2/w as s → 0.
    let k = if s < 0.5 * SMALL_ANGLE {
        2.0 / q.w
    } else {
        theta / s
    };
    v * k
}

/// Rotation matrix → rotation vector (through a robust matrix→quaternion conversion).
pub fn so3_log_mat(m: Mat3) -> Vec3 {
    so3_log(Rot::from_mat3(&m).normalize())
}

/// Rotation vector → rotation matrix.
pub fn so3_exp_mat(omega: Vec3) -> Mat3 {
    Mat3::from_quat(so3_exp(omega))
}

/// Geodesic scaling λ(γ, R) = exp(γ · log R) (paper eq. for the IGSO(3) forward process).
///
/// λ(1, R) = R, λ(0, R) = I and λ(a, λ(b, R)) = λ(ab, R) while |b·θ| and |ab·θ| stay below π.
pub fn lambda(gamma: Real, r: Rot) -> Rot {
    so3_exp(gamma * so3_log(r))
}

/// Rotation angle of `r` in radians, in [0, π].
pub fn rotation_angle(r: Rot) -> Real {
    let v = Vec3::new(r.x, r.y, r.z).length();
    2.0 * v.atan2(r.w.abs())
}

/// Geodesic distance between two rotations, in degrees, in [0, 180].
pub fn geodesic_deg(a: Rot, b: Rot) -> Real {
    rotation_angle(a.inverse() * b).to_degrees()
}

/// A rotation drawn uniformly (Haar measure) from SO(3) with Shoemake's method.
pub fn random_rotation<R: Rng + ?Sized>(rng: &mut R) -> Rot {
    let u1: Real = rng.random();
    let u2: Real = rng.random::<Real>() * std::f32::consts::TAU;
    let u3: Real = rng.random::<Real>() * std::f32::consts::TAU;
    let a = (1.0 - u1).sqrt();
    let b = u1.sqrt();
    Rot::from_xyzw(a * u2.sin(), a * u2.cos(), b * u3.sin(), b * u3.cos()).normalize()
}

/// A unit vector drawn uniformly on the sphere S².
pub fn random_unit_vector<R: Rng + ?Sized>(rng: &mut R) -> Vec3 {
    let z: Real = rng.random_range(-1.0..=1.0);
    let phi: Real = rng.random_range(0.0..std::f32::consts::TAU);
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// SE(3) composition `a ∘ b` (apply `b`, then `a`).
pub fn compose(a: &Pose, b: &Pose) -> Pose {
    *a * *b
}

/// SE(3) inverse.
pub fn inverse(p: &Pose) -> Pose {
    p.inverse()
}

/// The axis-aligned box `(centre, half)` that holds the box `(centre,
/// half)` of a local frame once placed at `p`: its centre moved, its half
/// extents through the rotation's absolute values (the rotated corners'
/// bounds).
pub fn placed_box(p: &Pose, centre: Vec3, half: Vec3) -> (Vec3, Vec3) {
    let m = Mat3::from_quat(p.rotation);
    let abs = Mat3::from_cols(m.x_axis.abs(), m.y_axis.abs(), m.z_axis.abs());
    (p.transform_point(centre), abs * half)
}

/// A pose from a rotation and a translation.
pub fn pose(rotation: Rot, translation: Vec3) -> Pose {
    Pose::from_parts(translation, rotation)
}

/// The rotation whose columns are the given orthonormal axes (right-handed).
pub fn rot_from_axes(x: Vec3, y: Vec3, z: Vec3) -> Rot {
    Rot::from_mat3(&Mat3::from_cols(x, y, z)).normalize()
}

/// Wire/array layout of a pose: `[x, y, z, qw, qx, qy, qz]` (DESIGN §3).
pub fn pose_to_array(p: &Pose) -> [Real; 7] {
    let t = p.translation;
    let q = p.rotation;
    [t.x, t.y, t.z, q.w, q.x, q.y, q.z]
}

/// Why an array is not a valid pose.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    #[error("pose contains a non-finite value: {0:?}")]
    NonFinite([Real; 7]),
    #[error("pose quaternion has norm {norm:.6}, expected 1 (±{tol}); normalise it before sending")]
    NotUnit { norm: Real, tol: Real },
}

/// Tolerance on |q| − 1 accepted from users (f32 round-trips of a unit quaternion).
pub const UNIT_QUAT_TOL: Real = lhgd_shared::limits::UNIT_QUATERNION_TOL;

/// Parse `[x, y, z, qw, qx, qy, qz]`; the quaternion must be unit within [`UNIT_QUAT_TOL`]
/// and is renormalised exactly.
pub fn pose_from_array(a: [Real; 7]) -> Result<Pose, PoseError> {
    if a.iter().any(|v| !v.is_finite()) {
        return Err(PoseError::NonFinite(a));
    }
    let q = Rot::from_xyzw(a[4], a[5], a[6], a[3]);
    let norm = q.length();
    if (norm - 1.0).abs() > UNIT_QUAT_TOL {
        return Err(PoseError::NotUnit {
            norm,
            tol: UNIT_QUAT_TOL,
        });
    }
    Ok(pose(q.normalize(), Vec3::new(a[0], a[1], a[2])))
}

/// Two poses agree within `tol_m` metres and `tol_deg` degrees.
pub fn poses_close(a: &Pose, b: &Pose, tol_m: Real, tol_deg: Real) -> bool {
    a.translation.distance(b.translation) <= tol_m && geodesic_deg(a.rotation, b.rotation) <= tol_deg
}

/// Any vector perpendicular to `v` (unit length); used to build frames.
pub fn any_perpendicular(v: Vec3) -> Vec3 {
    v.any_orthonormal_vector()
}

/// The 4-connected neighbours of cell `c` of a row-major grid `nx` cells wide
/// and `nz` rows high, in the order left, right, below, above (the floods of
/// the handle's opening, in the completion and in a mesh import, visit them so).
pub(crate) fn grid_neighbours4(c: usize, nx: usize, nz: usize) -> impl Iterator<Item = usize> {
    let (i, k) = (c % nx, c / nx);
    [
        (i > 0).then(|| c - 1),
        (i + 1 < nx).then(|| c + 1),
        (k > 0).then(|| c - nx),
        (k + 1 < nz).then(|| c + nx),
    ]
    .into_iter()
    .flatten()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::SeedableRng;
    use std::f32::consts::PI;

    #[test]
    fn a_grid_cell_has_its_four_neighbours_inside_the_grid_only() {
        let n = |c| grid_neighbours4(c, 4, 3).collect::<Vec<_>>();
        assert_eq!(n(0), [1, 4]);
        assert_eq!(n(5), [4, 6, 1, 9]);
        assert_eq!(n(11), [10, 7]);
        assert_eq!(n(3), [2, 7]);
    }

    fn same_rotation(a: Rot, b: Rot) -> Real {
        geodesic_deg(a, b)
    }

    fn axis_strategy() -> impl Strategy<Value = Vec3> {
        (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0)
            .prop_filter("non-degenerate axis", |(x, y, z)| {
                (x * x + y * y + z * z).sqrt() > 0.1
            })
            .prop_map(|(x, y, z)| Vec3::new(x, y, z).normalize())
    }

    /// Angles over the whole group, with extra mass within 1e-4 of 0 and of π.
    fn angle_strategy() -> impl Strategy<Value = Real> {
        prop_oneof![0.0f32..PI, (0.0f32..1e-4).prop_map(|e| PI - e), 0.0f32..1e-4,]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn exp_log_roundtrip(axis in axis_strategy(), theta in angle_strategy()) {
            let r = so3_exp(axis * theta);
            let back = so3_exp(so3_log(r));
            let d = same_rotation(r, back);
            prop_assert!(d < 0.05, "exp(log R) differs from R by {d} deg at θ={theta}");
            // log returns the angle itself (up to the π ambiguity of the axis sign).
            let w = so3_log(r);
            prop_assert!((w.length() - theta).abs() < 2e-3, "|log R| = {} vs θ = {theta}", w.length());
        }

        #[test]
        fn matrix_and_quaternion_maps_agree(axis in axis_strategy(), theta in angle_strategy()) {
            let m = so3_exp_mat(axis * theta);
            let back = so3_exp(so3_log_mat(m));
            let d = same_rotation(so3_exp(axis * theta), back);
            prop_assert!(d < 0.05, "matrix path differs by {d} deg at θ={theta}");
        }

        #[test]
        fn lambda_identities(axis in axis_strategy(), theta in angle_strategy()) {
            let r = so3_exp(axis * theta);
            prop_assert!(same_rotation(lambda(1.0, r), r) < 0.05);
            prop_assert!(rotation_angle(lambda(0.0, r)) < 1e-5);
        }

        #[test]
        fn lambda_composes(axis in axis_strategy(), theta in 0.0f32..PI, a in -2.0f32..2.0, b in -2.0f32..2.0) {
            // λ(a, λ(b, R)) = λ(ab, R) holds while neither scaled angle wraps past π.
            prop_assume!((b * theta).abs() < PI - 1e-2 && (a * b * theta).abs() < PI - 1e-2);
            let r = so3_exp(axis * theta);
            let lhs = lambda(a, lambda(b, r));
            let rhs = lambda(a * b, r);
            let d = same_rotation(lhs, rhs);
            prop_assert!(d < 0.05, "λ(a,λ(b,R)) vs λ(ab,R): {d} deg (a={a}, b={b}, θ={theta})");
        }

        #[test]
        fn pose_inverse_and_compose(axis in axis_strategy(), theta in 0.0f32..PI,
                                    tx in -1.0f32..1.0, ty in -1.0f32..1.0, tz in -1.0f32..1.0) {
            let p = pose(so3_exp(axis * theta), Vec3::new(tx, ty, tz));
            let id = compose(&p, &inverse(&p));
            prop_assert!(id.translation.length() < 1e-5);
            prop_assert!(rotation_angle(id.rotation) < 1e-3);
            let x = Vec3::new(0.3, -0.2, 0.1);
            let q = pose(so3_exp(axis.cross(Vec3::Z) * 0.5), Vec3::new(ty, tz, tx));
            let y1 = compose(&p, &q).transform_point(x);
            let y2 = p.transform_point(q.transform_point(x));
            prop_assert!(y1.distance(y2) < 1e-5);
        }
    }

    #[test]
    fn exp_matches_closed_form_rodrigues() {
        // Independent check against the Rodrigues matrix formula.
        let w = Vec3::new(0.3, -1.1, 0.7);
        let th = w.length();
        let k = w / th;
        let kx = Mat3::from_cols(
            Vec3::new(0.0, k.z, -k.y),
            Vec3::new(-k.z, 0.0, k.x),
            Vec3::new(k.y, -k.x, 0.0),
        );
        let rod = Mat3::IDENTITY + kx * th.sin() + kx * kx * (1.0 - th.cos());
        let m = so3_exp_mat(w);
        for c in 0..3 {
            assert!(
                (m.col(c) - rod.col(c)).length() < 1e-5,
                "column {c}: {:?} vs {:?}",
                m.col(c),
                rod.col(c)
            );
        }
    }

    #[test]
    fn geodesic_distance_values() {
        let a = so3_exp(Vec3::new(0.0, 0.0, 0.25));
        let b = so3_exp(Vec3::new(0.0, 0.0, 1.25));
        assert!((geodesic_deg(a, b) - 1.0f32.to_degrees()).abs() < 1e-3);
        let half = so3_exp(Vec3::X * PI);
        assert!((geodesic_deg(Rot::IDENTITY, half) - 180.0).abs() < 1e-3);
    }

    #[test]
    fn random_rotations_are_uniform_and_seeded() {
        // For Haar-uniform rotations the angle has density (1 − cos θ)/π, so
        // E[θ] = π/2 + 2/π and P(θ < π/2) = (π/2 − 1)/π.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let n = 40_000;
        let angles: Vec<Real> = (0..n)
            .map(|_| rotation_angle(random_rotation(&mut rng)))
            .collect();
        let mean = angles.iter().sum::<Real>() / n as Real;
        let expected = PI / 2.0 + 2.0 / PI;
        assert!((mean - expected).abs() < 0.01, "mean {mean} vs {expected}");
        let below = angles.iter().filter(|&&a| a < PI / 2.0).count() as Real / n as Real;
        let p = (PI / 2.0 - 1.0) / PI;
        assert!((below - p).abs() < 0.01, "P(θ<π/2) {below} vs {p}");
        let mut r1 = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut r2 = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        assert_eq!(random_rotation(&mut r1), random_rotation(&mut r2));
    }

    #[test]
    fn pose_array_roundtrip_and_errors() {
        let p = pose(so3_exp(Vec3::new(0.1, 0.2, 0.3)), Vec3::new(1.0, 2.0, 3.0));
        let back = pose_from_array(pose_to_array(&p)).unwrap();
        assert!(poses_close(&p, &back, 1e-6, 1e-3));
        assert!(matches!(
            pose_from_array([0.0, 0.0, f32::NAN, 1.0, 0.0, 0.0, 0.0]),
            Err(PoseError::NonFinite(_))
        ));
        assert!(matches!(
            pose_from_array([0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0]),
            Err(PoseError::NotUnit { .. })
        ));
    }
}
