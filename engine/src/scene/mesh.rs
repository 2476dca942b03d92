//! Triangle meshes: building blocks (revolve, sweep, box), OBJ in/out,
//! watertightness, area-weighted surface sampling.
//!
//! A mesh here may be a *union of closed shells* (a mug body plus a handle
//! tube whose ends sit inside the wall): "watertight" means every shell is
//! closed and consistently oriented — each directed edge has exactly one
//! reverse twin. Volumes and collisions never use the mesh; they use the
//! convex parts (`scene::solid`), so overlapping shells are harmless.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use rand::{Rng, RngExt};

use crate::geometry::{Pose, Real, Vec3};
use crate::scene::SceneError;

/// An indexed triangle mesh (counter-clockwise faces seen from outside).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMesh {
    pub vertices: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
}

/// Result of the watertightness check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Closure {
    /// Directed edges whose reverse twin is missing (holes, flipped faces).
    pub open_edges: usize,
    /// Directed edges used by more than one face (non-manifold).
    pub non_manifold_edges: usize,
}

impl Closure {
    pub fn is_watertight(&self) -> bool {
        self.open_edges == 0 && self.non_manifold_edges == 0
    }
}

impl TriMesh {
    /// Append another mesh (a new shell) to this one.
    pub fn append(&mut self, other: &TriMesh) {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles.extend(
            other
                .triangles
                .iter()
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
    }

    /// A copy with every vertex mapped through `pose`.
    pub fn transformed(&self, pose: &Pose) -> TriMesh {
        TriMesh {
            vertices: self.vertices.iter().map(|&v| pose.transform_point(v)).collect(),
            triangles: self.triangles.clone(),
        }
    }

    fn corners(&self, t: &[u32; 3]) -> [Vec3; 3] {
        [
            self.vertices[t[0] as usize],
            self.vertices[t[1] as usize],
            self.vertices[t[2] as usize],
        ]
    }

    /// Signed enclosed volume (m³); positive for outward-oriented closed shells.
    pub fn signed_volume(&self) -> Real {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = self.corners(t);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    /// Total surface area (m²).
    pub fn area(&self) -> Real {
        self.triangles
            .iter()
            .map(|t| triangle_area(self.corners(t)))
            .sum()
    }

    /// Axis-aligned bounds `(min, max)`.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.vertices.iter().fold(
            (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY)),
            |(lo, hi), &v| (lo.min(v), hi.max(v)),
        )
    }

    /// Reverse every face (turns an inward-oriented shell outward).
    pub fn flip(&mut self) {
        for t in &mut self.triangles {
            t.swap(1, 2);
        }
    }

    /// Orient a single closed shell outward (by the sign of its volume).
    pub fn oriented_outward(mut self) -> TriMesh {
        if self.signed_volume() < 0.0 {
            self.flip();
        }
        self
    }

    /// Check that the mesh is closed and consistently oriented.
    pub fn closure(&self) -> Closure {
        let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
        for t in &self.triangles {
            for k in 0..3 {
                *directed.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        let mut closure = Closure {
            open_edges: 0,
            non_manifold_edges: 0,
        };
        for (&(a, b), &n) in &directed {
            if n > 1 {
                closure.non_manifold_edges += 1;
            }
            if !directed.contains_key(&(b, a)) {
                closure.open_edges += 1;
            }
        }
        closure
    }

    /// The connected components (shells) of the mesh: triangles that share
    /// vertex indices, each with its own compact vertex list, in the order of
    /// their first triangle's root. A mug is usually a body shell and a handle
    /// shell that overlaps it.
    pub fn shells(&self) -> Vec<TriMesh> {
        let mesh = self;
        let n = mesh.vertices.len();
        let mut parent: Vec<usize> = (0..n).collect();
        fn find(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| i as usize);
            for (x, y) in [(a, b), (b, c)] {
                let (rx, ry) = (find(&mut parent, x), find(&mut parent, y));
                if rx != ry {
                    parent[rx] = ry;
                }
            }
        }
        let mut by_root: std::collections::BTreeMap<usize, Vec<[u32; 3]>> = Default::default();
        for t in &mesh.triangles {
            let r = find(&mut parent, t[0] as usize);
            by_root.entry(r).or_default().push(*t);
        }
        by_root
            .into_values()
            .map(|tris| {
                let mut map = std::collections::HashMap::new();
                let mut vertices = Vec::new();
                let triangles = tris
                    .iter()
                    .map(|t| {
                        t.map(|i| {
                            *map.entry(i).or_insert_with(|| {
                                vertices.push(mesh.vertices[i as usize]);
                                (vertices.len() - 1) as u32
                            })
                        })
                    })
                    .collect();
                TriMesh { vertices, triangles }
            })
            .collect()
    }

    /// Merge vertices with bit-identical positions (OBJ files from other tools
    /// often duplicate vertices per group, which would read as open edges).
    pub fn welded(&self) -> TriMesh {
        let mut index: HashMap<[u32; 3], u32> = HashMap::new();
        let mut vertices = Vec::new();
        let remap: Vec<u32> = self
            .vertices
            .iter()
            .map(|v| {
                let key = [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()];
                *index.entry(key).or_insert_with(|| {
                    vertices.push(*v);
                    (vertices.len() - 1) as u32
                })
            })
            .collect();
        let triangles = self
            .triangles
            .iter()
            .map(|t| [remap[t[0] as usize], remap[t[1] as usize], remap[t[2] as usize]])
            .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
            .collect();
        TriMesh { vertices, triangles }
    }

    /// `n` points drawn on the surface with probability proportional to area.
    /// Deterministic for a given RNG state.
    pub fn sample_surface<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Vec<Vec3> {
        let mut cumulative = Vec::with_capacity(self.triangles.len());
        let mut total = 0.0f64;
        for t in &self.triangles {
            total += triangle_area(self.corners(t)) as f64;
            cumulative.push(total);
        }
        if total <= 0.0 {
            return Vec::new();
        }
        (0..n)
            .map(|_| {
                let u: f64 = rng.random::<f64>() * total;
                let i = cumulative.partition_point(|&c| c < u).min(cumulative.len() - 1);
                let [a, b, c] = self.corners(&self.triangles[i]);
                // Uniform barycentric sample (reflection trick).
                let (mut r1, mut r2): (Real, Real) = (rng.random(), rng.random());
                if r1 + r2 > 1.0 {
                    r1 = 1.0 - r1;
                    r2 = 1.0 - r2;
                }
                a + (b - a) * r1 + (c - a) * r2
            })
            .collect()
    }

    /// Wavefront OBJ text. Fixed-point formatting (micrometres) so regenerated
    /// assets are byte-identical.
    pub fn to_obj(&self, header: &str) -> String {
        let mut s = String::with_capacity(self.vertices.len() * 40 + self.triangles.len() * 24);
        for line in header.lines() {
            let _ = writeln!(s, "# {line}");
        }
        for v in &self.vertices {
            let _ = writeln!(s, "v {} {} {}", fmt_coord(v.x), fmt_coord(v.y), fmt_coord(v.z));
        }
        for t in &self.triangles {
            let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
        }
        s
    }

    /// Read any Wavefront OBJ (all objects/groups merged, polygons triangulated,
    /// duplicate vertices welded).
    pub fn load_obj(path: &Path) -> Result<TriMesh, SceneError> {
        if !path.exists() {
            return Err(SceneError::MissingFile {
                path: path.to_path_buf(),
                hint: "check the path; procedural assets are regenerated with `lhgd assets --out assets/`",
            });
        }
        let opts = tobj::LoadOptions {
            triangulate: true,
            ..Default::default()
        };
        let (models, _) = tobj::load_obj(path, &opts).map_err(|e| SceneError::Obj {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let mut mesh = TriMesh::default();
        for m in &models {
            let base = mesh.vertices.len() as u32;
            mesh.vertices.extend(
                m.mesh
                    .positions
                    .chunks_exact(3)
                    .map(|p| Vec3::new(p[0], p[1], p[2])),
            );
            mesh.triangles.extend(
                m.mesh
                    .indices
                    .chunks_exact(3)
                    .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
            );
        }
        if mesh.triangles.is_empty() {
            return Err(SceneError::Obj {
                path: path.to_path_buf(),
                message: "the file holds no faces".into(),
            });
        }
        if mesh.vertices.iter().any(|v| !v.is_finite()) {
            return Err(SceneError::Obj {
                path: path.to_path_buf(),
                message: "a vertex has a non-finite coordinate".into(),
            });
        }
        Ok(mesh.welded())
    }
}

/// Micrometre fixed-point, with "-0.000000" normalised to "0.000000".
fn fmt_coord(x: Real) -> String {
    let s = format!("{x:.6}");
    if s == "-0.000000" { "0.000000".into() } else { s }
}

fn triangle_area([a, b, c]: [Vec3; 3]) -> Real {
    0.5 * (b - a).cross(c - a).length()
}

/// Surface of revolution about +z of a profile `(r, z)` that starts and ends on
/// the axis (r = 0): a closed shell with a pole at each end.
/// Returns the mesh and, per profile point, the indices of its ring vertices.
pub fn revolve(profile: &[(Real, Real)], segments: usize) -> (TriMesh, Vec<Vec<u32>>) {
    assert!(profile.len() >= 3, "a revolve profile needs at least 3 points");
    assert!(profile[0].0 == 0.0 && profile[profile.len() - 1].0 == 0.0);
    let mut mesh = TriMesh::default();
    let mut rings: Vec<Vec<u32>> = Vec::with_capacity(profile.len());
    for &(r, z) in profile {
        if r == 0.0 {
            mesh.vertices.push(Vec3::new(0.0, 0.0, z));
            rings.push(vec![(mesh.vertices.len() - 1) as u32]);
        } else {
            let start = mesh.vertices.len() as u32;
            for k in 0..segments {
                let phi = std::f32::consts::TAU * k as Real / segments as Real;
                mesh.vertices.push(Vec3::new(r * phi.cos(), r * phi.sin(), z));
            }
            rings.push((start..start + segments as u32).collect());
        }
    }
    for w in rings.windows(2) {
        stitch(&mut mesh, &w[0], &w[1], true);
    }
    (mesh.oriented_outward(), rings)
}

/// Join two rings (or a pole and a ring) with triangles.
fn stitch(mesh: &mut TriMesh, a: &[u32], b: &[u32], closed: bool) {
    let n = a.len().max(b.len());
    let count = if closed { n } else { n - 1 };
    for k in 0..count {
        let k1 = (k + 1) % n;
        match (a.len(), b.len()) {
            (1, _) => mesh.triangles.push([a[0], b[k], b[k1]]),
            (_, 1) => mesh.triangles.push([a[k], b[0], a[k1]]),
            _ => {
                mesh.triangles.push([a[k], b[k], b[k1]]);
                mesh.triangles.push([a[k], b[k1], a[k1]]);
            }
        }
    }
}

/// A tube swept along a polyline: the 2-D `profile` (offsets along the frame's
/// normal and binormal) is carried by parallel-transported frames starting
/// from `normal_hint` (projected perpendicular to the first tangent).
/// Both ends are capped. Returns the closed shell and the world-space ring
/// points at every centreline vertex (the convex parts are hulls of
/// consecutive rings).
pub fn sweep(centreline: &[Vec3], profile: &[(Real, Real)], normal_hint: Vec3) -> (TriMesh, Vec<Vec<Vec3>>) {
    assert!(
        centreline.len() >= 2,
        "a sweep needs at least two centreline points"
    );
    let n = centreline.len();
    let tangent_at = |i: usize| -> Vec3 {
        let prev = if i == 0 {
            centreline[1] - centreline[0]
        } else {
            centreline[i] - centreline[i - 1]
        };
        let next = if i + 1 == n {
            centreline[n - 1] - centreline[n - 2]
        } else {
            centreline[i + 1] - centreline[i]
        };
        (prev.normalize() + next.normalize()).normalize()
    };
    let mut t_prev = tangent_at(0);
    let mut normal = (normal_hint - t_prev * normal_hint.dot(t_prev)).normalize();
    if !normal.is_finite() {
        normal = t_prev.any_orthonormal_vector();
    }
    let mut rings = Vec::with_capacity(n);
    let mut mesh = TriMesh::default();
    let mut ring_indices: Vec<Vec<u32>> = Vec::with_capacity(n);
    for (i, &c) in centreline.iter().enumerate() {
        let t = tangent_at(i);
        // Parallel transport: rotate the normal by the rotation taking t_prev to t.
        normal = crate::geometry::Rot::from_rotation_arc(t_prev, t) * normal;
        normal = (normal - t * normal.dot(t)).normalize();
        t_prev = t;
        let binormal = t.cross(normal);
        let ring: Vec<Vec3> = profile
            .iter()
            .map(|&(u, v)| c + normal * u + binormal * v)
            .collect();
        let start = mesh.vertices.len() as u32;
        mesh.vertices.extend_from_slice(&ring);
        ring_indices.push((start..start + ring.len() as u32).collect());
        rings.push(ring);
    }
    for w in ring_indices.windows(2) {
        stitch(&mut mesh, &w[0], &w[1], true);
    }
    // Caps: a centre vertex fanned to the first and last rings.
    for (end, ring) in [(0usize, &ring_indices[0]), (n - 1, &ring_indices[n - 1])] {
        mesh.vertices.push(centreline[end]);
        let c = (mesh.vertices.len() - 1) as u32;
        let pole = [c];
        if end == 0 {
            stitch(&mut mesh, &pole, ring, true);
        } else {
            stitch(&mut mesh, ring, &pole, true);
        }
    }
    (mesh.oriented_outward(), rings)
}

/// A circular profile of `radius` with `segments` points.
pub fn circle_profile(radius: Real, segments: usize) -> Vec<(Real, Real)> {
    (0..segments)
        .map(|k| {
            let a = std::f32::consts::TAU * k as Real / segments as Real;
            (radius * a.cos(), radius * a.sin())
        })
        .collect()
}

/// A rectangular profile with half-extents `(hu, hv)`.
pub fn rect_profile(hu: Real, hv: Real) -> Vec<(Real, Real)> {
    vec![(hu, hv), (-hu, hv), (-hu, -hv), (hu, -hv)]
}

/// An axis-aligned box shell centred at `centre` with half-extents `half`.
pub fn box_mesh(centre: Vec3, half: Vec3) -> TriMesh {
    let corners: Vec<Vec3> = (0..8)
        .map(|i| {
            let s = Vec3::new(
                if i & 1 == 0 { -1.0 } else { 1.0 },
                if i & 2 == 0 { -1.0 } else { 1.0 },
                if i & 4 == 0 { -1.0 } else { 1.0 },
            );
            centre + s * half
        })
        .collect();
    // Faces as quads (outward when seen from outside), split into triangles.
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let mut triangles = Vec::with_capacity(12);
    for q in quads {
        triangles.push([q[0], q[1], q[2]]);
        triangles.push([q[0], q[2], q[3]]);
    }
    TriMesh {
        vertices: corners,
        triangles,
    }
    .oriented_outward()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn box_is_closed_with_exact_volume_and_area() {
        let m = box_mesh(Vec3::new(1.0, 2.0, 3.0), Vec3::new(0.5, 1.0, 1.5));
        assert!(m.closure().is_watertight());
        assert!((m.signed_volume() - 6.0).abs() < 1e-5, "{}", m.signed_volume());
        assert!((m.area() - 22.0).abs() < 1e-4);
    }

    #[test]
    fn revolved_cylinder_approaches_pi_r2_h() {
        let (m, _) = revolve(&[(0.0, 0.0), (1.0, 0.0), (1.0, 2.0), (0.0, 2.0)], 256);
        assert!(m.closure().is_watertight());
        let exact = std::f32::consts::PI * 2.0;
        assert!((m.signed_volume() - exact).abs() / exact < 1e-3);
    }

    #[test]
    fn swept_tube_is_closed_and_has_cylinder_volume() {
        let line: Vec<Vec3> = (0..11).map(|i| Vec3::new(0.0, 0.0, i as Real * 0.1)).collect();
        let (m, rings) = sweep(&line, &circle_profile(0.1, 128), Vec3::X);
        assert!(m.closure().is_watertight());
        assert_eq!(rings.len(), 11);
        let exact = std::f32::consts::PI * 0.01;
        assert!(
            (m.signed_volume() - exact).abs() / exact < 1e-3,
            "{}",
            m.signed_volume()
        );
    }

    #[test]
    fn a_missing_face_is_an_open_mesh() {
        let mut m = box_mesh(Vec3::ZERO, Vec3::ONE);
        m.triangles.pop();
        let c = m.closure();
        assert!(!c.is_watertight());
        assert_eq!(c.open_edges, 3);
    }

    #[test]
    fn surface_samples_are_on_the_surface_and_seeded() {
        let m = box_mesh(Vec3::ZERO, Vec3::new(1.0, 2.0, 3.0));
        let mut r1 = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut r2 = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let a = m.sample_surface(2000, &mut r1);
        assert_eq!(a, m.sample_surface(2000, &mut r2));
        for p in &a {
            let d = (p.abs() - Vec3::new(1.0, 2.0, 3.0)).max_element();
            assert!(d.abs() < 1e-5, "{p:?} is off the surface");
        }
        // Area weighting: the two z faces hold 2*(2*4)/(2*(8+12+24)) = 8/44 of the area.
        let zf = a.iter().filter(|p| (p.z.abs() - 3.0).abs() < 1e-5).count() as Real / 2000.0;
        assert!((zf - 8.0 / 44.0).abs() < 0.03, "{zf}");
    }

    #[test]
    fn obj_roundtrip_preserves_geometry() {
        let m = box_mesh(Vec3::new(0.1, 0.2, 0.3), Vec3::new(0.01, 0.02, 0.03));
        let dir = std::env::temp_dir().join(format!("lhgd-mesh-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("box.obj");
        std::fs::write(&p, m.to_obj("test box")).unwrap();
        let back = TriMesh::load_obj(&p).unwrap();
        assert!(back.closure().is_watertight());
        assert!((back.signed_volume() - m.signed_volume()).abs() < 1e-9);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
