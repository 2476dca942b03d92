//! A rack's surface samples turned into one candidate's mug frame, kept for
//! all of that candidate's proposals.
//!
//! Why: GDC re-noises only a candidate's translation, so every proposal of
//! one candidate maps a rack sample `s` into the mug's frame as `Q·s + t`
//! with the same rotation `Q` and its own `t`. `Pose::transform_point` is
//! exactly `rotation * p + translation`, so `Q·s`, computed once and kept,
//! plus `t` is the same f32 result as transforming `s` anew — the rotation
//! (about 30 flops) leaves the inner loop of the correction. Turned samples
//! are kept only for chunks an overlap test has visited (centres) or
//! searched (points): most of the rack's chunks are never near the mug.

use crate::geometry::{Rot, Vec3};
use crate::scene::Rack;

/// Marks a chunk whose points are not turned yet.
const NOT_TURNED: u32 = u32::MAX;

/// The turned centres and samples of one rack's chunks, for one rotation.
pub struct RotatedRack<'r> {
    rack: &'r Rack,
    /// The rotation they are turned by (`None` before the first use).
    rotation: Option<Rot>,
    /// Bit per chunk: is its centre turned?
    has_centre: Vec<u64>,
    centres: Vec<Vec3>,
    /// Per chunk: where its turned points start in `points`, or [`NOT_TURNED`].
    start: Vec<u32>,
    points: Vec<Vec3>,
}

impl<'r> RotatedRack<'r> {
    /// Empty (nothing is allocated before the first [`Self::turn_by`]: a
    /// known mug's correction never asks).
    pub fn new(rack: &'r Rack) -> RotatedRack<'r> {
        RotatedRack {
            rack,
            rotation: None,
            has_centre: Vec::new(),
            centres: Vec::new(),
            start: Vec::new(),
            points: Vec::new(),
        }
    }

    /// Whether this holds samples of `rack` (the same object, not an equal one).
    pub fn is_of(&self, rack: &Rack) -> bool {
        std::ptr::eq(self.rack, rack)
    }

    /// Use `rotation` from now on: what was turned by another one is dropped.
    pub fn turn_by(&mut self, rotation: Rot) {
        // Bit for bit: a rotation equal as a number but not in its bits
        // (−0 against 0) turns samples into other bits.
        let bits = |r: Rot| r.to_array().map(f32::to_bits);
        if self.rotation.map(bits) != Some(bits(rotation)) {
            let n = self.rack.surface.len();
            self.rotation = Some(rotation);
            self.has_centre.clear();
            self.has_centre.resize(n.div_ceil(64), 0);
            self.centres.resize(n, Vec3::ZERO);
            self.start.clear();
            self.start.resize(n, NOT_TURNED);
            self.points.clear();
        }
    }

    /// The rotation of [`Self::turn_by`] (a use before it is a bug).
    fn turning(&self) -> Rot {
        self.rotation.expect("RotatedRack used before turn_by")
    }

    /// Chunk `c`'s centre turned by the rotation of [`Self::turn_by`].
    #[inline]
    pub fn centre(&mut self, c: usize) -> Vec3 {
        if self.has_centre[c / 64] >> (c % 64) & 1 == 0 {
            self.centres[c] = self.turning() * self.rack.surface[c].centre;
            self.has_centre[c / 64] |= 1 << (c % 64);
        }
        self.centres[c]
    }

    /// Chunk `c`'s samples turned by the rotation of [`Self::turn_by`].
    #[inline]
    pub fn points(&mut self, c: usize) -> &[Vec3] {
        let chunk = &self.rack.surface[c].points;
        if self.start[c] == NOT_TURNED {
            self.start[c] = self.points.len() as u32;
            let q = self.turning();
            self.points.extend(chunk.iter().map(|&s| q * s));
        }
        let s = self.start[c] as usize;
        &self.points[s..s + chunk.len()]
    }
}
