//! The broad procedural rack family (issue #18): a mount — a base plate and a
//! post, a mug-tree disc and a post, or a wall board — and one to four hooks
//! of varied length, height, tilt, azimuth, cross-section and curvature
//! (straight, curved up, J-shaped tip).
//!
//! Like the mugs, racks carry their split: `Train` racks are the only ones a
//! rack-general dataset is made from; `Unseen` instances of the same family
//! and `OutOfFamily` racks (each outside the family in at least one parameter)
//! are held out; the paper's five racks are `Paper`, test racks of their own.
//! Every rack is drawn from its own RNG stream of the seed, so adding
//! training racks changes no held-out rack.

use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::geometry::Real;
use crate::scene::rack::{HookParams, Mount, RackParams, Section};

/// Which set a rack belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RackSplit {
    /// The paper's five racks: test racks, never in a rack-general dataset.
    #[default]
    Paper,
    /// Drawn from the family; the only racks a rack-general dataset uses.
    Train,
    /// New instances of the family: never trained on.
    Unseen,
    /// Outside the family in at least one parameter: never trained on.
    OutOfFamily,
    /// A user's own mesh (`lhgd rack import`).
    User,
}

impl RackSplit {
    pub fn name(self) -> &'static str {
        match self {
            RackSplit::Paper => "paper",
            RackSplit::Train => "train",
            RackSplit::Unseen => "unseen",
            RackSplit::OutOfFamily => "out_of_family",
            RackSplit::User => "user",
        }
    }

    pub fn is_paper(&self) -> bool {
        *self == RackSplit::Paper
    }
}

/// A closed interval of a parameter.
type Range = (Real, Real);

/// A region of the rack parameter space.
#[derive(Debug, Clone)]
pub struct RackRegion {
    pub mounts: &'static [Mount],
    /// Hooks per rack (inclusive).
    pub hooks: (usize, usize),
    /// Post (or board) height (m).
    pub post_height: Range,
    /// Root heights, as the lowest height (m) and the clearance kept below the top.
    pub lowest_hook: Real,
    /// Rod length along the centreline (m).
    pub length: Range,
    pub tilt_deg: Range,
    /// Round rods' radius (m).
    pub round_radius: Range,
    /// Rectangular bars: horizontal width and vertical thickness (m).
    pub rect_width: Range,
    pub rect_thickness: Range,
    /// Shares of rectangular bars, and of curved and J-tipped rods.
    pub rect_share: Real,
    pub curved_share: Real,
    pub j_share: Real,
    pub bend_deg: Range,
    pub tip_deg: Range,
}

/// Height two hooks at nearly the same azimuth (or lateral place) keep apart,
/// so that a mug hung on one clears the other (m).
const STACK_GAP: Real = 0.10;
/// Hooks closer than this in azimuth (degrees) count as stacked.
const STACK_AZIMUTH: Real = 100.0;
/// Lateral spacing of hooks on a wall board (m): a 110 mm mug plus play.
const WALL_SPACING: Range = (0.13, 0.17);
/// Draws of a layout before a hook is dropped.
const LAYOUT_DRAWS: usize = 32;

impl RackRegion {
    /// The family every training rack and unseen instance is drawn from.
    pub const FAMILY: RackRegion = RackRegion {
        mounts: &[Mount::Plate, Mount::Disc, Mount::Wall],
        hooks: (1, 4),
        post_height: (0.32, 0.50),
        lowest_hook: 0.16,
        length: (0.08, 0.20),
        tilt_deg: (0.0, 35.0),
        round_radius: (0.003, 0.007),
        rect_width: (0.006, 0.012),
        rect_thickness: (0.004, 0.008),
        rect_share: 0.3,
        curved_share: 0.25,
        j_share: 0.2,
        bend_deg: (20.0, 60.0),
        tip_deg: (40.0, 80.0),
    };

    /// Out-of-family regions, each outside [`RackRegion::FAMILY`] in at least
    /// one parameter (cycled by rack index).
    pub const OUT_OF_FAMILY: [RackRegion; 3] = [
        // Long, steep rods: length and tilt both beyond the family.
        RackRegion {
            length: (0.21, 0.25),
            tilt_deg: (38.0, 45.0),
            curved_share: 0.0,
            j_share: 0.0,
            ..RackRegion::FAMILY
        },
        // A low, squat stand: every hook below the family's lowest height.
        RackRegion {
            mounts: &[Mount::Plate, Mount::Disc],
            post_height: (0.17, 0.19),
            lowest_hook: 0.13,
            hooks: (1, 2),
            ..RackRegion::FAMILY
        },
        // Thin wire hooks: rods thinner than the family's, strongly curved.
        RackRegion {
            round_radius: (0.0020, 0.0026),
            rect_share: 0.0,
            curved_share: 0.6,
            j_share: 0.4,
            bend_deg: (60.0, 75.0),
            ..RackRegion::FAMILY
        },
    ];

    fn range<R: Rng + ?Sized>(rng: &mut R, (lo, hi): Range) -> Real {
        if hi > lo { rng.random_range(lo..=hi) } else { lo }
    }

    fn hook<R: Rng + ?Sized>(
        &self,
        rng: &mut R,
        height: Real,
        azimuth_deg: Real,
        lateral: Real,
    ) -> HookParams {
        let section = if rng.random::<Real>() < self.rect_share {
            Section::Rect {
                width: Self::range(rng, self.rect_width),
                thickness: Self::range(rng, self.rect_thickness),
            }
        } else {
            Section::Round {
                radius: Self::range(rng, self.round_radius),
            }
        };
        let shape = rng.random::<Real>();
        let (bend_deg, tip_deg) = if shape < self.curved_share {
            (Self::range(rng, self.bend_deg), 0.0)
        } else if shape < self.curved_share + self.j_share {
            (0.0, Self::range(rng, self.tip_deg))
        } else {
            (0.0, 0.0)
        };
        HookParams {
            label: String::new(),
            height,
            azimuth_deg,
            tilt_deg: Self::range(rng, self.tilt_deg),
            bend_deg,
            length: Self::range(rng, self.length),
            section,
            tip_deg,
            lateral,
        }
    }

    /// Draw one rack. Hook labels are `hook_0`, `hook_1`, … in the order the
    /// rack lists them; what a hook *is* (higher, tilted, leftmost …) comes from
    /// its geometry ([`crate::language::HookFacts`]).
    pub fn sample<R: Rng + ?Sized>(&self, id: &str, rng: &mut R) -> RackParams {
        let mount = self.mounts[rng.random_range(0..self.mounts.len())];
        let n = rng.random_range(self.hooks.0..=self.hooks.1);
        let post_height = Self::range(rng, self.post_height);
        let heights = (self.lowest_hook, post_height - 0.04);
        let mut hooks: Vec<HookParams> = Vec::with_capacity(n);
        let (base_half, post_radius) = match mount {
            Mount::Wall => {
                let spacing = Self::range(rng, WALL_SPACING);
                let half_width = 0.5 * spacing * n as Real + 0.02;
                for i in 0..n {
                    let lateral = (i as Real - 0.5 * (n - 1) as Real) * spacing;
                    let h = Self::range(rng, heights);
                    let az = Self::range(rng, (-10.0, 10.0));
                    hooks.push(self.hook(rng, h, az, lateral));
                }
                ([0.0, half_width, 0.0], Self::range(rng, (0.008, 0.012)))
            }
            Mount::Plate | Mount::Disc => {
                let start = Self::range(rng, (0.0, 360.0));
                let jitter = 60.0 / n as Real;
                for i in 0..n {
                    let az = start + 360.0 * i as Real / n as Real + Self::range(rng, (-jitter, jitter));
                    let az = az.rem_euclid(360.0);
                    // Heights redrawn until the hooks stacked above one another
                    // keep STACK_GAP; a hook that never fits is left out.
                    let placed = (0..LAYOUT_DRAWS).map(|_| Self::range(rng, heights)).find(|&h| {
                        hooks.iter().all(|o| {
                            let gap = (o.azimuth_deg - az).rem_euclid(360.0);
                            gap.min(360.0 - gap) >= STACK_AZIMUTH || (o.height - h).abs() >= STACK_GAP
                        })
                    });
                    if let Some(h) = placed {
                        hooks.push(self.hook(rng, h, az, 0.0));
                    }
                }
                let half = Self::range(rng, (0.08, 0.13));
                let thickness = Self::range(rng, (0.006, 0.010));
                ([half, half, thickness], Self::range(rng, (0.010, 0.016)))
            }
        };
        for (i, h) in hooks.iter_mut().enumerate() {
            h.label = format!("hook_{i}");
        }
        RackParams {
            id: id.into(),
            base_half,
            post_radius,
            post_height,
            hooks,
            mount,
        }
    }
}

/// RNG stream offsets of the held-out splits (disjoint from the training racks').
const UNSEEN_STREAM: u64 = 1 << 32;
const OUT_OF_FAMILY_STREAM: u64 = 2 << 32;
/// Racks' streams are disjoint from the mugs' (the library shares one seed).
const RACK_STREAM: u64 = 1 << 48;

/// Id of the `i`-th rack of a split.
pub fn rack_id(split: RackSplit, i: usize) -> String {
    match split {
        RackSplit::Train => format!("rack_train_{i:03}"),
        RackSplit::Unseen => format!("rack_unseen_{i:03}"),
        RackSplit::OutOfFamily => format!("rack_ood_{i:03}"),
        RackSplit::User => format!("rack_user_{i:03}"),
        RackSplit::Paper => format!("rack_paper_{i:03}"),
    }
}

/// The parameters of rack `i` of a split: the same whatever the number drawn.
pub fn family_rack(seed: u64, split: RackSplit, i: usize) -> RackParams {
    let (region, stream) = match split {
        RackSplit::Unseen => (&RackRegion::FAMILY, UNSEEN_STREAM + i as u64),
        RackSplit::OutOfFamily => (
            &RackRegion::OUT_OF_FAMILY[i % RackRegion::OUT_OF_FAMILY.len()],
            OUT_OF_FAMILY_STREAM + i as u64,
        ),
        _ => (&RackRegion::FAMILY, i as u64),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(RACK_STREAM + stream);
    region.sample(&rack_id(split, i), &mut rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Rack;

    #[test]
    fn family_racks_are_valid_solids_with_separated_hooks() {
        let mut mounts = std::collections::HashSet::new();
        let mut counts = std::collections::HashSet::new();
        for i in 0..40 {
            let p = family_rack(5, RackSplit::Train, i);
            assert!(
                (1..=4).contains(&p.hooks.len()),
                "{}: {} hooks",
                p.id,
                p.hooks.len()
            );
            mounts.insert(format!("{:?}", p.mount));
            counts.insert(p.hooks.len());
            let rack = Rack::generate(&p).unwrap();
            assert!(rack.mesh.closure().is_watertight(), "{}", p.id);
            for h in &p.hooks {
                assert!(h.height >= RackRegion::FAMILY.lowest_hook && h.height <= p.post_height);
                assert!(h.section.bounding_radius() <= 0.0073, "{}", p.id);
            }
            // Hooks stacked at one azimuth keep their gap (post mounts).
            if p.mount != Mount::Wall {
                for (a, x) in p.hooks.iter().enumerate() {
                    for y in &p.hooks[a + 1..] {
                        let gap = (x.azimuth_deg - y.azimuth_deg).rem_euclid(360.0);
                        assert!(
                            gap.min(360.0 - gap) >= STACK_AZIMUTH || (x.height - y.height).abs() >= STACK_GAP
                        );
                    }
                }
            }
        }
        assert_eq!(mounts.len(), 3, "every mount drawn: {mounts:?}");
        assert!(counts.len() >= 3, "hook counts {counts:?}");
    }

    #[test]
    fn a_rack_does_not_depend_on_how_many_are_drawn() {
        assert_eq!(
            family_rack(3, RackSplit::Unseen, 4),
            family_rack(3, RackSplit::Unseen, 4)
        );
        assert_ne!(
            family_rack(3, RackSplit::Unseen, 4),
            family_rack(3, RackSplit::Train, 4)
        );
    }

    #[test]
    fn out_of_family_racks_leave_the_family() {
        let f = &RackRegion::FAMILY;
        for i in 0..9 {
            let p = family_rack(2, RackSplit::OutOfFamily, i);
            let outside = p.hooks.iter().any(|h| {
                h.length > f.length.1
                    || h.tilt_deg > f.tilt_deg.1
                    || h.height < f.lowest_hook
                    || matches!(h.section, Section::Round { radius } if radius < f.round_radius.0)
            });
            assert!(outside, "{}: {p:?}", p.id);
        }
    }
}
