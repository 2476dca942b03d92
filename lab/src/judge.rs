//! An independent overlap judge for evaluation: mesh against mesh, sharing no
//! code with the solver's convex-part separating-axis test (`engine::scene::solid`),
//! so GDC — which stops on that test — cannot grade its own work.
//!
//! Each triangle mesh is split into its closed shells (a mug's body and its
//! handle tube; a rack's base, post and hooks). A point is inside a shell by
//! ray parity (parry's BVH ray cast, repeated past each hit), and its depth is
//! its distance to that shell's surface. The penetration of a placed mug is
//! the deepest of: dense surface samples of the rack inside the mug, and dense
//! surface samples of the mug inside the rack. Sampling bounds the error: with
//! the spacing used here (≈ 1 mm on the rack, ≈ 1–1.6 mm on the mug) a
//! penetration of 0.5 mm or more is never missed entirely, and its depth is
//! underestimated by at most the sagitta of one sample spacing.

use lhgd_engine::geometry::{Pose, Real, Vec3};
use lhgd_engine::scene::mesh::TriMesh;
use lhgd_engine::scene::{Mug, Rack};
use parry3d::query::{PointQuery, Ray, RayCast};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Surface samples per m² (≈ 1 per mm²).
const RACK_DENSITY: Real = 1.0e6;
/// Mug samples (its surface is ≈ 0.03–0.08 m²).
const MUG_SAMPLES: usize = 30_000;

/// One closed shell, ready for inside tests and distances.
struct Shell {
    mesh: parry3d::shape::TriMesh,
    lo: Vec3,
    hi: Vec3,
}

impl Shell {
    fn contains(&self, p: Vec3) -> bool {
        if p.cmplt(self.lo).any() || p.cmpgt(self.hi).any() {
            return false;
        }
        // An irrational direction, so rays graze no edge of the axis-aligned tessellations.
        let dir = Vec3::new(0.5773, 0.6123, 0.5402).normalize();
        let mut origin = p;
        let mut crossings = 0;
        for _ in 0..64 {
            match self.mesh.cast_local_ray(&Ray::new(origin, dir), Real::MAX, false) {
                Some(t) => {
                    crossings += 1;
                    origin += dir * (t + 1e-6);
                }
                None => break,
            }
        }
        crossings % 2 == 1
    }

    fn depth(&self, p: Vec3) -> Real {
        if !self.contains(p) {
            return 0.0;
        }
        self.mesh.distance_to_local_point(p, false)
    }
}

/// A solid given by its mesh: the union of its closed shells.
pub struct MeshSolid {
    shells: Vec<Shell>,
    /// Surface samples (asset frame), for testing against the other solid.
    samples: Vec<Vec3>,
}

impl MeshSolid {
    fn new(mesh: &TriMesh, samples: usize, seed: u64) -> MeshSolid {
        let shells = mesh
            .shells()
            .into_iter()
            .filter_map(|m| {
                let (lo, hi) = m.vertices.iter().fold(
                    (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY)),
                    |(lo, hi), &v| (lo.min(v), hi.max(v)),
                );
                let mesh = parry3d::shape::TriMesh::new(m.vertices, m.triangles).ok()?;
                Some(Shell { mesh, lo, hi })
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut pts = mesh.sample_surface(samples, &mut rng);
        pts.extend_from_slice(&mesh.vertices);
        MeshSolid { shells, samples: pts }
    }

    pub fn of_mug(mug: &Mug) -> MeshSolid {
        MeshSolid::new(&mug.mesh, MUG_SAMPLES, 1)
    }

    pub fn of_rack(rack: &Rack) -> MeshSolid {
        let area: Real = rack
            .mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| rack.mesh.vertices[i as usize]);
                0.5 * (b - a).cross(c - a).length()
            })
            .sum();
        MeshSolid::new(&rack.mesh, (area * RACK_DENSITY) as usize, 2)
    }

    /// Depth of `p` (this solid's frame) inside the union of its shells (0 outside).
    pub fn depth(&self, p: Vec3) -> Real {
        self.shells.iter().map(|s| s.depth(p)).fold(0.0, Real::max)
    }

    fn bounds(&self) -> (Vec3, Vec3) {
        self.shells.iter().fold(
            (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY)),
            |(lo, hi), s| (lo.min(s.lo), hi.max(s.hi)),
        )
    }
}

/// Deepest interpenetration (m) of two solids at world poses `pa`, `pb`.
pub fn penetration(a: &MeshSolid, pa: &Pose, b: &MeshSolid, pb: &Pose) -> Real {
    let one_way = |from: &MeshSolid, pf: &Pose, into: &MeshSolid, pi: &Pose| {
        let to_into = pi.inverse() * *pf;
        let (lo, hi) = into.bounds();
        from.samples
            .iter()
            .map(|&p| to_into.transform_point(p))
            .filter(|p| !(p.cmplt(lo).any() || p.cmpgt(hi).any()))
            .map(|p| into.depth(p))
            .fold(0.0, Real::max)
    };
    one_way(a, pa, b, pb).max(one_way(b, pb, a, pa))
}

/// Whether two solids are at least `gap` apart: no surface sample of `b` lies
/// within `gap` of `a`'s shells (parry's mesh distance, only for samples
/// inside a shell's box grown by `gap`; it stops at the first sample that is
/// closer). Only meaningful for solids that do not interpenetrate: callers
/// have [`penetration`] in hand already and ask this only when it is 0, so it
/// is not computed again here.
pub fn clear_by(a: &MeshSolid, pa: &Pose, b: &MeshSolid, pb: &Pose, gap: Real) -> bool {
    let to_a = pa.inverse() * *pb;
    let grow = Vec3::splat(gap);
    !b.samples.iter().any(|&p| {
        let p = to_a.transform_point(p);
        a.shells.iter().any(|s| {
            !(p.cmplt(s.lo - grow).any() || p.cmpgt(s.hi + grow).any())
                && s.mesh.distance_to_local_point(p, true) < gap
        })
    })
}

/// Points of a view that must lie on the handle's free part for the view to
/// count as showing the handle.
const HANDLE_SEEN_POINTS: usize = 10;

/// Whether a cloud (mug frame) shows the mug's handle: at least
/// [`HANDLE_SEEN_POINTS`] of its points lie within the tube's radius + 2 mm of
/// the free part of the handle's centreline (the outer 60 % of its reach from
/// the body, away from where it joins the wall). From the true geometry, not
/// the solver's: the evaluation splits its verdicts by it. A mug without a
/// handle loop or parameters never shows one.
pub fn handle_seen(mug: &Mug, cloud: &[Vec3]) -> bool {
    let (Some(handle), Some(params)) = (&mug.handle, &mug.meta.params) else {
        return false;
    };
    let radial = |p: &Vec3| p.x.hypot(p.y);
    let (lo, hi) = handle
        .points
        .iter()
        .map(radial)
        .fold((Real::INFINITY, Real::default()), |(a, b), r| {
            (a.min(r), b.max(r))
        });
    let free: Vec<Vec3> = handle
        .points
        .iter()
        .copied()
        .filter(|p| radial(p) >= lo + 0.4 * (hi - lo))
        .collect();
    let reach = params.handle_radius + 0.002;
    cloud
        .iter()
        .filter(|p| free.iter().any(|c| c.distance(**p) <= reach))
        .take(HANDLE_SEEN_POINTS)
        .count()
        >= HANDLE_SEEN_POINTS
}

#[cfg(test)]
mod tests {
    use super::*;
    use lhgd_engine::geometry::{Rot, compose, pose};
    use lhgd_engine::scene::{AssetLibrary, HangSide, hang_pose};

    fn lib() -> AssetLibrary {
        AssetLibrary::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets")).unwrap()
    }

    #[test]
    fn a_mug_splits_into_body_and_handle_and_a_point_in_the_wall_is_inside() {
        let lib = lib();
        let mug = lib.mug("mug_train_000").unwrap();
        let s = MeshSolid::of_mug(mug);
        assert_eq!(s.shells.len(), 2, "body and handle tube");
        let p = mug.meta.params.as_ref().unwrap();
        // Mid-wall at half height, on the side away from the handle.
        let z = 0.5 * p.height;
        let r = p.outer_radius_at(z) - 0.5 * p.wall;
        let inside = Vec3::new(-r, 0.0, z);
        let d = s.depth(inside);
        assert!((d - 0.5 * p.wall).abs() < 0.6e-3, "depth {d} for wall {}", p.wall);
        assert_eq!(
            s.depth(Vec3::new(0.0, 0.0, 0.5 * p.height)),
            0.0,
            "the cavity is empty"
        );
        assert_eq!(s.depth(Vec3::new(1.0, 0.0, 0.0)), 0.0);
    }

    #[test]
    fn a_cloud_shows_the_handle_only_when_points_lie_on_its_tube() {
        let lib = lib();
        for id in ["mug_train_000", "mug_unseen_003", "mug_ood_001"] {
            let mug = lib.mug(id).unwrap();
            let cloud = mug.sample_cloud(2000, &mut ChaCha8Rng::seed_from_u64(4));
            assert!(
                handle_seen(mug, &cloud),
                "{id}: the whole surface shows the handle"
            );
            // The half of the mug away from the handle (+x) shows none of it.
            let back: Vec<Vec3> = cloud.iter().copied().filter(|p| p.x < 0.0).collect();
            assert!(!handle_seen(mug, &back), "{id}: the back half shows no handle");
        }
    }

    #[test]
    fn a_hung_mug_is_free_and_a_mug_pushed_onto_the_rod_is_not() {
        let lib = lib();
        let rack = lib.rack("rack_height").unwrap();
        let rs = MeshSolid::of_rack(rack);
        for id in ["mug_train_000", "mug_unseen_003", "mug_ood_001"] {
            let mug = lib.mug(id).unwrap();
            let ms = MeshSolid::of_mug(mug);
            let world = pose(Rot::from_rotation_z(0.4), Vec3::new(0.5, 0.1, 0.0));
            let hung = compose(&world, &hang_pose(mug, rack, 0, HangSide::Left, 0.6).unwrap());
            let free = penetration(&ms, &hung, &rs, &world);
            assert!(free < 1e-4, "{id}: hung pose penetrates {free} m");
            // Pushed down by the clearance less the rod radius, plus 4 mm: the
            // handle's outer arc sinks into the 5 mm rod by a few millimetres.
            let clear = mug.meta.handle_opening.unwrap().clearance;
            let sunk = pose(
                hung.rotation,
                hung.translation - Vec3::Z * (clear - 0.005 + 0.004),
            );
            let d = penetration(&ms, &sunk, &rs, &world);
            assert!(d > 1e-3, "{id}: sunk pose penetrates only {d} m");
        }
    }
}
