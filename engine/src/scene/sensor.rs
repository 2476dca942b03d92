//! One depth camera's view of a mesh: the cloud a user's sensor returns.
//!
//! A pinhole camera at `eye`, looking at the mesh's centre, casts one ray per
//! pixel of a jittered grid that covers the mesh's bounding sphere; the first
//! hit of each ray is a point. The cloud therefore has a real sensor's
//! self-occlusion (the far wall, the inside below the rim's line of sight, the
//! handle behind the body) and its sampling (per pixel, not per area: grazing
//! surfaces are sparse), which a half-space crop of an area-sampled cloud has
//! not (a camera sees about a quarter of a mug's surface, not a half).
//!
//! Rays are cast with parry's BVH (`parry3d::shape::TriMesh`), so the cost is
//! about one microsecond per ray; a 1024-point view casts about 3 000.

use parry3d::query::{Ray, RayCast};
use rand::{Rng, RngExt};

use crate::geometry::{Real, Vec3};
use crate::scene::mesh::TriMesh;

/// Why a view could not be taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ViewError {
    #[error("the mesh has no triangles to see")]
    EmptyMesh,
    #[error("the camera ({distance} m from the centre) is inside the mesh's bounding sphere ({radius} m)")]
    CameraInside { distance: Real, radius: Real },
    #[error("the camera saw nothing of the mesh")]
    NothingVisible,
}

/// A mesh ready for ray casting (its BVH is built once).
pub struct RayMesh {
    shape: parry3d::shape::TriMesh,
    centre: Vec3,
    radius: Real,
}

impl std::fmt::Debug for RayMesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RayMesh")
            .field("triangles", &self.shape.num_triangles())
            .field("centre", &self.centre)
            .field("radius", &self.radius)
            .finish()
    }
}

impl RayMesh {
    pub fn new(mesh: &TriMesh) -> Result<RayMesh, ViewError> {
        if mesh.triangles.is_empty() || mesh.vertices.is_empty() {
            return Err(ViewError::EmptyMesh);
        }
        let (lo, hi) = mesh.vertices.iter().fold(
            (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY)),
            |(lo, hi), &v| (lo.min(v), hi.max(v)),
        );
        let centre = (lo + hi) * 0.5;
        let radius = mesh
            .vertices
            .iter()
            .map(|v| v.distance(centre))
            .fold(0.0, Real::max);
        let shape = parry3d::shape::TriMesh::new(mesh.vertices.clone(), mesh.triangles.clone())
            .map_err(|_| ViewError::EmptyMesh)?;
        Ok(RayMesh {
            shape,
            centre,
            radius,
        })
    }

    /// Centre of the bounding box (what the camera looks at).
    pub fn centre(&self) -> Vec3 {
        self.centre
    }

    /// Radius of the bounding sphere about [`RayMesh::centre`].
    pub fn radius(&self) -> Real {
        self.radius
    }

    /// First hit of the ray `origin + t·dir` (|dir| = 1), if any.
    pub fn first_hit(&self, origin: Vec3, dir: Vec3) -> Option<Real> {
        self.shape
            .cast_local_ray(&Ray::new(origin, dir), Real::MAX, false)
    }

    /// [`Self::view`]'s points without their rays: what a noise-free camera
    /// at `eye` reports.
    pub fn view_points<R: Rng + ?Sized>(
        &self,
        eye: Vec3,
        n: usize,
        rng: &mut R,
    ) -> Result<Vec<Vec3>, ViewError> {
        Ok(self.view(eye, n, rng)?.into_iter().map(|(p, _)| p).collect())
    }

    /// `n` points seen by a camera at `eye` (mesh frame) looking at the centre,
    /// noise-free, each with the unit direction of its ray. The grid is refined
    /// until at least `n` rays hit, then `n` hits are drawn without replacement,
    /// so the point density is uniform in the image, as a depth sensor's is.
    pub fn view<R: Rng + ?Sized>(
        &self,
        eye: Vec3,
        n: usize,
        rng: &mut R,
    ) -> Result<Vec<(Vec3, Vec3)>, ViewError> {
        let to_centre = self.centre - eye;
        let distance = to_centre.length();
        if distance <= self.radius * 1.001 {
            return Err(ViewError::CameraInside {
                distance,
                radius: self.radius,
            });
        }
        let forward = to_centre / distance;
        let helper = if forward.z.abs() < 0.9 { Vec3::Z } else { Vec3::X };
        let right = forward.cross(helper).normalize();
        let up = right.cross(forward);
        // The image plane at unit distance; its square covers the bounding sphere.
        let half = (self.radius / distance).asin().tan();
        // Start with the pixel count the silhouette usually needs; refine if short.
        let mut side = ((n.max(1) as Real * 2.0).sqrt().ceil() as usize).max(4);
        for _ in 0..6 {
            let mut hits = Vec::new();
            let pixel = 2.0 * half / side as Real;
            for row in 0..side {
                for col in 0..side {
                    let u = -half + (col as Real + rng.random::<Real>()) * pixel;
                    let v = -half + (row as Real + rng.random::<Real>()) * pixel;
                    let dir = (forward + right * u + up * v).normalize();
                    if let Some(t) = self.first_hit(eye, dir) {
                        hits.push((eye + dir * t, dir));
                    }
                }
            }
            if hits.len() >= n {
                // Partial Fisher–Yates: the first n are a uniform draw.
                for i in 0..n {
                    let j = rng.random_range(i..hits.len());
                    hits.swap(i, j);
                }
                hits.truncate(n);
                return Ok(hits);
            }
            if hits.is_empty() && side > 512 {
                break;
            }
            let short = n as Real / hits.len().max(1) as Real;
            side = ((side as Real) * (short * 1.2).sqrt().clamp(1.2, 8.0)).ceil() as usize;
        }
        Err(ViewError::NothingVisible)
    }
}

/// How a single view is degraded, as a depth sensor degrades it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorNoise {
    /// Standard deviation of Gaussian noise per coordinate (m).
    pub std: Real,
    /// Fraction of points that are "flying pixels": moved along their ray by
    /// up to ±`outlier_range` (depth edges mix foreground and background).
    pub outlier_fraction: Real,
    pub outlier_range: Real,
}

/// A random camera position: a direction uniform on the sphere about `centre`
/// at a distance drawn from `distance` (m).
pub fn random_eye<R: Rng + ?Sized>(centre: Vec3, distance: (Real, Real), rng: &mut R) -> Vec3 {
    let dir = crate::geometry::random_unit_vector(rng);
    centre + dir * rng.random_range(distance.0..=distance.1)
}

/// Apply `noise` to a view in place (points keep their ray directions).
pub fn degrade<R: Rng + ?Sized>(view: &mut [(Vec3, Vec3)], noise: &SensorNoise, rng: &mut R) {
    use rand_distr::{Distribution, Normal};
    let gauss = (noise.std > 0.0).then(|| Normal::new(0.0, noise.std).expect("finite positive std"));
    for (p, dir) in view.iter_mut() {
        if let Some(g) = &gauss {
            *p += Vec3::new(g.sample(rng), g.sample(rng), g.sample(rng));
        }
        if noise.outlier_fraction > 0.0 && rng.random_bool(noise.outlier_fraction.clamp(0.0, 1.0) as f64) {
            *p += *dir * rng.random_range(-noise.outlier_range..=noise.outlier_range);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::mesh::revolve;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A closed unit-ish box as a mesh (12 triangles, outward faces).
    fn cube(h: Real) -> TriMesh {
        let v = |x: Real, y: Real, z: Real| Vec3::new(x * h, y * h, z * h);
        let vertices = vec![
            v(-1., -1., -1.),
            v(1., -1., -1.),
            v(1., 1., -1.),
            v(-1., 1., -1.),
            v(-1., -1., 1.),
            v(1., -1., 1.),
            v(1., 1., 1.),
            v(-1., 1., 1.),
        ];
        let triangles = vec![
            [0, 2, 1],
            [0, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
            [0, 1, 5],
            [0, 5, 4],
            [1, 2, 6],
            [1, 6, 5],
            [2, 3, 7],
            [2, 7, 6],
            [3, 0, 4],
            [3, 4, 7],
        ];
        TriMesh { vertices, triangles }
    }

    #[test]
    fn a_camera_on_an_axis_sees_only_the_face_toward_it() {
        let m = RayMesh::new(&cube(0.05)).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let view = m.view(Vec3::new(0.0, 0.0, 0.7), 500, &mut rng).unwrap();
        assert_eq!(view.len(), 500);
        for (p, _) in &view {
            assert!((p.z - 0.05).abs() < 1e-5, "only the top face is visible: {p}");
            assert!(p.x.abs() <= 0.05 + 1e-5 && p.y.abs() <= 0.05 + 1e-5);
        }
    }

    #[test]
    fn a_camera_sees_the_near_side_of_a_cylinder_and_never_the_far_one() {
        // A closed cylinder of radius 4 cm, seen from +x: nothing with x < 0 is visible.
        let profile = [(0.0, 0.0), (0.04, 0.0), (0.04, 0.1), (0.0, 0.1)];
        let (mesh, _) = revolve(&profile, 32);
        let m = RayMesh::new(&mesh).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let eye = Vec3::new(0.6, 0.0, 0.05);
        let view = m.view(eye, 1000, &mut rng).unwrap();
        assert!(view.iter().all(|(p, _)| p.x > -1e-3), "far side seen");
        // Every point is the first surface along its ray from the eye.
        for (p, dir) in &view {
            let t = m.first_hit(eye, *dir).unwrap();
            assert!((eye + *dir * t).distance(*p) < 1e-4);
        }
    }

    /// A camera sees about a quarter of a mug's surface (self-occlusion), not
    /// the half a half-space crop keeps: the fraction of area-sampled surface
    /// points that are the first hit from the eye, averaged over views.
    #[test]
    fn a_camera_sees_about_a_quarter_of_a_mug() {
        let mug = crate::scene::library::generate_mug(2024, crate::scene::mug::MugSplit::Train, 3).unwrap();
        let m = &mug.rays;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let surface = mug.mesh.sample_surface(4000, &mut rng);
        let mut fractions = Vec::new();
        for _ in 0..24 {
            let eye = random_eye(m.centre(), (0.4, 1.0), &mut rng);
            let seen = surface
                .iter()
                .filter(|&&p| {
                    let d = p - eye;
                    let dist = d.length();
                    m.first_hit(eye, d / dist).is_some_and(|t| t > dist - 1e-4)
                })
                .count();
            fractions.push(seen as Real / surface.len() as Real);
        }
        let mean = fractions.iter().sum::<Real>() / fractions.len() as Real;
        assert!(
            (0.18..0.42).contains(&mean),
            "a camera sees {mean} of the surface: {fractions:?}"
        );
        // And every view the sensor returns is such a first hit.
        let eye = random_eye(m.centre(), (0.4, 1.0), &mut rng);
        for (p, dir) in m.view(eye, 512, &mut rng).unwrap() {
            let t = m.first_hit(eye, dir).unwrap();
            assert!((eye + dir * t).distance(p) < 1e-4);
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_view_and_another_seed_another() {
        let m = RayMesh::new(&cube(0.04)).unwrap();
        let eye = Vec3::new(0.3, 0.4, 0.2);
        let a = m.view(eye, 300, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        let b = m.view(eye, 300, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        let c = m.view(eye, 300, &mut ChaCha8Rng::seed_from_u64(10)).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn a_camera_inside_the_bounding_sphere_or_an_empty_mesh_is_an_error() {
        let m = RayMesh::new(&cube(0.05)).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        assert!(matches!(
            m.view(Vec3::new(0.0, 0.0, 0.06), 10, &mut rng),
            Err(ViewError::CameraInside { .. })
        ));
        let empty = TriMesh {
            vertices: vec![],
            triangles: vec![],
        };
        assert_eq!(RayMesh::new(&empty).unwrap_err(), ViewError::EmptyMesh);
    }

    #[test]
    fn outliers_move_along_their_ray_and_noise_has_its_spread() {
        let m = RayMesh::new(&cube(0.05)).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let clean = m.view(Vec3::new(0.0, 0.0, 0.7), 2000, &mut rng).unwrap();
        let mut noisy = clean.clone();
        degrade(
            &mut noisy,
            &SensorNoise {
                std: 0.002,
                outlier_fraction: 0.0,
                outlier_range: 0.0,
            },
            &mut rng,
        );
        let var = clean
            .iter()
            .zip(&noisy)
            .map(|((a, _), (b, _))| (a.x - b.x).powi(2))
            .sum::<Real>()
            / clean.len() as Real;
        assert!((var.sqrt() - 0.002).abs() < 0.0003, "std {}", var.sqrt());
        let mut flying = clean.clone();
        degrade(
            &mut flying,
            &SensorNoise {
                std: 0.0,
                outlier_fraction: 0.05,
                outlier_range: 0.03,
            },
            &mut rng,
        );
        let moved: Vec<_> = clean
            .iter()
            .zip(&flying)
            .filter(|((a, _), (b, _))| a != b)
            .collect();
        assert!((50..=150).contains(&moved.len()), "{} outliers", moved.len());
        for ((a, dir), (b, _)) in moved {
            let off = *b - *a;
            assert!(off.cross(*dir).length() < 1e-5, "outliers move along the ray");
            assert!(off.length() <= 0.03 + 1e-6);
        }
    }
}
