//! The rack-general model's view of a rack (issue #18): everything in the
//! frame of the hook the mug goes on, and that hook told by its geometry.
//!
//! The paper conditions on a sentence embedding of a hook's label and reads
//! the goal in the rack frame; that works for racks whose labels it was
//! trained on and nowhere else ("the second hook" of an unseen rack names no
//! embedding the network knows). A rack-general model instead takes the hook
//! that grounding chose ([`crate::language`], from the hook's geometry) and
//! works in that hook's frame, where every hook of every rack starts at the
//! origin and leaves along +x: the goal distribution is nearly the same for
//! all racks, and the network only has to learn how a mug hangs on a rod of
//! a given shape, with the rest of the rack (the post, other hooks) in its
//! cloud as obstacles.
//!
//! Hook frame: origin at the centreline's first point (where the rod leaves
//! the post), +z the rack's up (gravity stays gravity), +x the rod's
//! horizontal direction (root to tip, projected on the ground plane).

use crate::geometry::{Pose, Real, Rot, Vec3, pose};
use crate::scene::Hook;
use crate::scene::rack::Section;

/// Centreline points of the descriptor, evenly spaced in arc length.
pub const DESCRIPTOR_POINTS: usize = 8;
/// Descriptor width: the points (x, y, z each) and four section numbers.
pub const DESCRIPTOR_LEN: usize = 3 * DESCRIPTOR_POINTS + 4;
/// Centreline coordinates are given in decimetres, section sizes in
/// centimetres, so that the descriptor's entries are of order one.
const POINT_SCALE: Real = 10.0;
const SECTION_SCALE: Real = 100.0;

/// The hook's frame in the rack frame (rack ← hook).
pub fn hook_frame(hook: &Hook) -> Pose {
    let c = &hook.centreline;
    let root = c[0];
    // The root-to-tip direction, else the first segment's, else +x (a
    // vertical rod has no horizontal direction).
    let horizontal = |v: Vec3| {
        let h = Vec3::new(v.x, v.y, 0.0);
        (h.length() > 1e-6).then(|| h.normalize())
    };
    let x = horizontal(c[c.len() - 1] - root)
        .or_else(|| c.get(1).and_then(|&p| horizontal(p - root)))
        .unwrap_or(Vec3::X);
    pose(Rot::from_rotation_z(x.y.atan2(x.x)), root)
}

/// What the rack-general model is told about the chosen hook: its
/// centreline resampled in the hook frame, and its section (round or
/// rectangular, bounding radius, width, thickness).
pub fn hook_descriptor(hook: &Hook) -> Vec<f32> {
    let frame = hook_frame(hook);
    let mut out = Vec::with_capacity(DESCRIPTOR_LEN);
    for i in 0..DESCRIPTOR_POINTS {
        let (p, _) = hook.point_at(i as Real / (DESCRIPTOR_POINTS - 1) as Real);
        let local = frame.inverse_transform_point(p) * POINT_SCALE;
        out.extend(local.to_array());
    }
    let (rect, width, thickness) = match hook.section {
        Section::Round { radius } => (0.0, 2.0 * radius, 2.0 * radius),
        Section::Rect { width, thickness } => (1.0, width, thickness),
    };
    out.extend([
        rect,
        hook.section.bounding_radius() * SECTION_SCALE,
        width * SECTION_SCALE,
        thickness * SECTION_SCALE,
    ]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Rack;
    use crate::scene::rack::standard_racks;

    #[test]
    fn every_hook_starts_at_the_origin_and_leaves_along_x() {
        for p in standard_racks() {
            let rack = Rack::generate(&p).unwrap();
            for hook in &rack.hooks {
                let f = hook_frame(hook);
                let root = f.inverse_transform_point(hook.centreline[0]);
                let tip = f.inverse_transform_point(*hook.centreline.last().unwrap());
                assert!(root.length() < 1e-6, "{root}");
                assert!(tip.x > 0.05 && tip.y.abs() < 1e-5, "{}: tip {tip}", hook.label);
                // Gravity is untouched.
                assert!((f.rotation * Vec3::Z - Vec3::Z).length() < 1e-6);
                let d = hook_descriptor(hook);
                assert_eq!(d.len(), DESCRIPTOR_LEN);
                assert!(d.iter().all(|v| v.is_finite() && v.abs() < 10.0), "{d:?}");
            }
        }
    }

    #[test]
    fn the_descriptor_tells_the_hooks_of_a_rack_apart_but_not_a_turned_copy() {
        // Two hooks that differ only in azimuth and height look the same in
        // their own frames: the descriptor carries shape, not place.
        let rack = Rack::generate(&standard_racks()[1]).unwrap(); // higher / lower
        let (a, b) = (hook_descriptor(&rack.hooks[0]), hook_descriptor(&rack.hooks[1]));
        assert!(
            a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-4),
            "{a:?} vs {b:?}"
        );
        // Hooks of different shape differ.
        for i in [0, 2, 3, 4] {
            let rack = Rack::generate(&standard_racks()[i]).unwrap();
            let (a, b) = (hook_descriptor(&rack.hooks[0]), hook_descriptor(&rack.hooks[1]));
            let diff: f32 = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum();
            assert!(diff > 0.1, "{}: {diff}", rack.meta.id);
        }
    }
}
