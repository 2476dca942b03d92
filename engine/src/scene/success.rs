//! The success test of DESIGN §8, and hand-built hanging poses.
//!
//! Success = the hook's centreline passes through the surface spanned by the
//! mug's handle loop (an odd number of crossings) AND the mug solid and the
//! rack solid interpenetrate by no more than a tolerance (0.5 mm).

use crate::geometry::{Pose, Real, Vec3, pose, rot_from_axes};
use crate::scene::asset::{Mug, Rack};

/// Penetration tolerance of the success test (m).
pub const OVERLAP_TOL: Real = 0.0005;

/// Which way a hung mug's opening faces, seen along the rod from the post.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HangSide {
    /// Opening to the left of the rod (mug +y along the rod).
    Left,
    /// Opening to the right of the rod (mug +y against the rod).
    Right,
}

/// Does the centreline of `rack.hooks[hook]` pass through the mug's handle loop?
///
/// Poses are world poses of the two asset frames. A mug without a handle loop
/// (a user's mesh imported without one) is never threaded.
pub fn hook_through_handle(mug: &Mug, mug_pose: &Pose, rack: &Rack, hook: usize, rack_pose: &Pose) -> bool {
    crossings(mug, mug_pose, rack, hook, rack_pose) % 2 == 1
}

/// Number of times the hook centreline crosses the handle-loop surface.
pub fn crossings(mug: &Mug, mug_pose: &Pose, rack: &Rack, hook: usize, rack_pose: &Pose) -> usize {
    let (Some(handle), Some(h)) = (&mug.handle, rack.hooks.get(hook)) else {
        return 0;
    };
    // Everything in the mug frame: mug⁻¹ ∘ rack.
    let rack_in_mug = mug_pose.inverse() * *rack_pose;
    let pts: Vec<Vec3> = h
        .centreline
        .iter()
        .map(|&p| rack_in_mug.transform_point(p))
        .collect();
    pts.windows(2)
        .filter(|w| handle.crossing(w[0], w[1]).is_some())
        .count()
}

/// Do the mug and the rack solids interpenetrate by more than `tol` metres?
pub fn overlaps(mug: &Mug, mug_pose: &Pose, rack: &Rack, rack_pose: &Pose, tol: Real) -> bool {
    mug.solid.overlaps(mug_pose, &rack.solid, rack_pose, tol)
}

/// The full success verdict for one placed mug.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    /// The hook threaded through the handle, if any.
    pub hook: Option<usize>,
    /// Deepest mug–rack penetration (m), 0 when apart.
    pub penetration: Real,
    pub success: bool,
}

/// Success on any hook of the rack.
pub fn verdict(mug: &Mug, mug_pose: &Pose, rack: &Rack, rack_pose: &Pose) -> Verdict {
    let hook = (0..rack.hooks.len()).find(|&i| hook_through_handle(mug, mug_pose, rack, i, rack_pose));
    let penetration = mug
        .solid
        .penetration(mug_pose, &rack.solid, rack_pose)
        .map_or(0.0, |p| p.depth);
    Verdict {
        hook,
        penetration,
        success: hook.is_some() && penetration <= OVERLAP_TOL,
    }
}

/// A hand-built hanging pose (rack frame): the hook threads the centre of the
/// handle opening at arc-length fraction `s` along the rod, the handle points
/// straight up (perpendicular to the rod), the opening faces `side`.
///
/// This is not a physical rest pose (gravity would tilt the mug); it is the
/// threaded start of the physics settling and the reference pose of tests.
/// `None` for a mug without a handle loop.
pub fn hang_pose(mug: &Mug, rack: &Rack, hook: usize, side: HangSide, s: Real) -> Option<Pose> {
    let opening = mug.opening_centre()?;
    let (p, d) = rack.hooks.get(hook)?.point_at(s);
    let y = match side {
        HangSide::Left => d,
        HangSide::Right => -d,
    };
    let x = Vec3::Z.reject_from_normalized(d).normalize();
    let z = x.cross(y);
    let r = rot_from_axes(x, y, z);
    Some(pose(r, p - r * opening))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Rot, compose, so3_exp};
    use crate::scene::mug::{HandleShape, MugRegion, MugSplit};
    use crate::scene::rack::standard_racks;
    use rand::SeedableRng;

    fn mugs() -> Vec<Mug> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        HandleShape::ALL
            .iter()
            .enumerate()
            .map(|(i, &shape)| {
                let region = if i % 2 == 0 {
                    MugRegion::FAMILY
                } else {
                    MugRegion::OUT_OF_FAMILY[i % 3].clone()
                };
                let p = region.sample(shape, &mut rng);
                Mug::generate(&format!("m{i}"), MugSplit::Train, &p).unwrap()
            })
            .collect()
    }

    fn racks() -> Vec<Rack> {
        standard_racks()
            .iter()
            .map(|p| Rack::generate(p).unwrap())
            .collect()
    }

    fn world() -> Pose {
        pose(so3_exp(Vec3::new(0.0, 0.0, 0.7)), Vec3::new(0.4, -0.2, 0.75))
    }

    #[test]
    fn hung_mug_is_threaded_and_free_on_every_hook() {
        let rack_pose = world();
        for mug in mugs() {
            for rack in racks() {
                for hook in 0..rack.hooks.len() {
                    for side in [HangSide::Left, HangSide::Right] {
                        let local = hang_pose(&mug, &rack, hook, side, 0.6).unwrap();
                        let mug_pose = compose(&rack_pose, &local);
                        let who = format!(
                            "{} on {}/{} {side:?}",
                            mug.meta.id, rack.meta.id, rack.hooks[hook].label
                        );
                        assert!(
                            hook_through_handle(&mug, &mug_pose, &rack, hook, &rack_pose),
                            "{who}: not threaded"
                        );
                        let pen = mug.solid.penetration(&mug_pose, &rack.solid, &rack_pose);
                        assert!(
                            !overlaps(&mug, &mug_pose, &rack, &rack_pose, OVERLAP_TOL),
                            "{who}: overlaps by {pen:?}"
                        );
                        let other = 1 - hook;
                        assert!(
                            !hook_through_handle(&mug, &mug_pose, &rack, other, &rack_pose),
                            "{who}: threaded on the other hook"
                        );
                        assert!(verdict(&mug, &mug_pose, &rack, &rack_pose).success, "{who}");
                    }
                }
            }
        }
    }

    #[test]
    fn mug_three_cm_below_the_hook_is_not_threaded() {
        let rack_pose = world();
        let rack = &racks()[1];
        for mug in mugs() {
            let local = hang_pose(&mug, rack, 0, HangSide::Left, 0.6).unwrap();
            let hung = compose(&rack_pose, &local);
            let lowered = |dz: Real| compose(&pose(Rot::IDENTITY, Vec3::new(0.0, 0.0, -dz)), &hung);
            // 3 cm down the rod sits above the opening (for the largest handles it
            // grazes the handle's top, so only the threading is asserted there).
            assert!(
                !hook_through_handle(&mug, &lowered(0.03), rack, 0, &rack_pose),
                "{}",
                mug.meta.id
            );
            assert!(!verdict(&mug, &lowered(0.03), rack, &rack_pose).success);
            // 6 cm down the mug is clear of the hook altogether.
            assert!(
                !hook_through_handle(&mug, &lowered(0.06), rack, 0, &rack_pose),
                "{}",
                mug.meta.id
            );
            assert!(
                !overlaps(&mug, &lowered(0.06), rack, &rack_pose, OVERLAP_TOL),
                "{}",
                mug.meta.id
            );
        }
    }

    #[test]
    fn mug_pushed_into_the_post_overlaps() {
        let rack_pose = world();
        let rack = &racks()[0];
        for mug in mugs() {
            // Opening 1 cm from the post surface: the body (radius ≥ 3.4 cm) is in the post.
            let s = 0.01 / rack.hooks[0].length();
            let local = hang_pose(&mug, rack, 0, HangSide::Right, s).unwrap();
            let mug_pose = compose(&rack_pose, &local);
            assert!(hook_through_handle(&mug, &mug_pose, rack, 0, &rack_pose));
            let pen = mug
                .solid
                .penetration(&mug_pose, &rack.solid, &rack_pose)
                .expect("touches the post");
            assert!(pen.depth > 0.01, "{}: only {} m deep", mug.meta.id, pen.depth);
            assert!(!verdict(&mug, &mug_pose, rack, &rack_pose).success);
        }
    }

    #[test]
    fn rod_in_the_handle_plane_pierces_the_material() {
        let rack_pose = world();
        let rack = &racks()[3];
        for mug in mugs() {
            for hook in 0..2 {
                let local = hang_pose(&mug, rack, hook, HangSide::Left, 0.6).unwrap();
                // Turn the mug 90° about its handle axis (vertical) around the opening centre:
                // the rod now lies in the loop plane and runs through handle and wall.
                let c = local.transform_point(mug.opening_centre().unwrap());
                let turn = pose(so3_exp(Vec3::Z * std::f32::consts::FRAC_PI_2), Vec3::ZERO);
                let about = compose(&compose(&pose(Rot::IDENTITY, c), &turn), &pose(Rot::IDENTITY, -c));
                let mug_pose = compose(&rack_pose, &compose(&about, &local));
                assert!(
                    overlaps(&mug, &mug_pose, rack, &rack_pose, OVERLAP_TOL),
                    "{} hook {hook}",
                    mug.meta.id
                );
            }
        }
    }
}
