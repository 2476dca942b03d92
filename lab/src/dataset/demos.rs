//! Ground-truth hanging poses from physics (DESIGN §8, paper §VI-A).
//!
//! For each (mug, hook) the mug starts threaded: the hook through the centre of
//! its handle opening at a random place along the rod, turned about the rod by
//! a random angle and shifted inside the opening (both bounded so the handle
//! stays threaded). rapier then lets it settle; the rest pose is kept only if
//! it is at rest, did not fall, still hangs on that hook with the opening to
//! the side it started on, and passes the geometric success test.

use lhgd_engine::geometry::{Pose, Real, Rot, Vec3, compose, pose, pose_to_array};
use lhgd_engine::scene::success::verdict;
use lhgd_engine::scene::{HangSide, Mug, Rack, hang_pose};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::physics::{SimParams, settle};

/// Dataset 1 (one hanging orientation per hook) or Dataset 2 (both).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    Ds1,
    Ds2,
}

impl Variant {
    /// The folder name under `data/` that `lhgd dataset` writes by default.
    pub fn folder_name(self) -> &'static str {
        match self {
            Variant::Ds1 => "ds1",
            Variant::Ds2 => "ds2",
        }
    }
}

/// One kept demonstration, in the rack frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Demo {
    pub mug: String,
    pub rack: String,
    pub hook: usize,
    pub label: String,
    pub side: HangSide,
    /// Rest pose of the mug frame in the rack frame, `[x, y, z, qw, qx, qy, qz]`.
    pub goal: [Real; 7],
    /// Threaded start pose it settled from (rack frame).
    pub start: [Real; 7],
    /// Simulated seconds to rest.
    pub settle_time: Real,
}

/// What happened for one (mug, hook) pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairReport {
    pub mug: String,
    pub rack: String,
    pub label: String,
    pub kept: usize,
    pub tried: usize,
    /// Rejections by cause.
    pub fell: usize,
    pub not_at_rest: usize,
    /// At rest but not threaded on this hook any more.
    pub unthreaded: usize,
    /// At rest and threaded, but overlapping the rack beyond tolerance.
    pub overlapping: usize,
    /// Came to rest with the opening on the other side.
    pub side_flipped: usize,
    pub mean_settle_time: Real,
}

/// Settings of demonstration synthesis.
#[derive(Debug, Clone)]
pub struct DemoParams {
    pub demos: usize,
    pub variant: Variant,
    pub seed: u64,
    /// Give up on a pair after `demos × max_tries_factor` attempts.
    pub max_tries_factor: usize,
    /// Largest turn about the rod at the start (degrees).
    pub max_turn_deg: Real,
    pub sim: SimParams,
}

impl DemoParams {
    pub fn new(demos: usize, variant: Variant, seed: u64) -> DemoParams {
        DemoParams {
            demos,
            variant,
            seed,
            max_tries_factor: 4,
            max_turn_deg: 25.0,
            sim: SimParams::default(),
        }
    }
}

/// The RNG stream of one pair: independent of scheduling, so the parallel run
/// gives the same demos as a serial one.
pub fn pair_rng(seed: u64, mug_index: usize, rack_index: usize, hook: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(((mug_index as u64) << 16) | ((rack_index as u64) << 4) | hook as u64);
    rng
}

/// Which side the opening of a mug at `p` (rack frame) faces, relative to a rod
/// with tangent `d`: the sign of the mug's +z on up × d.
pub fn side_of(p: &Pose, d: Vec3) -> HangSide {
    let z = p.rotation * Vec3::Z;
    if z.dot(Vec3::Z.cross(d)) >= 0.0 {
        HangSide::Left
    } else {
        HangSide::Right
    }
}

/// A random threaded start pose (rack frame), or `None` if the mug has no opening.
pub fn threaded_start<R: Rng + ?Sized>(
    mug: &Mug,
    rack: &Rack,
    hook: usize,
    side: HangSide,
    max_turn_deg: Real,
    rng: &mut R,
) -> Option<Pose> {
    let h = &rack.hooks[hook];
    let opening = mug.meta.handle_opening?;
    let p = mug.meta.params.as_ref();
    // Keep the body clear of the post: the opening at least a body radius (+8 mm) out.
    let body_r = p.map_or(0.05, |p| p.radius.max(p.top_radius()));
    let s_min = ((body_r + 0.008) / h.length()).min(0.8);
    let s = rng.random_range(s_min..=0.85f32.max(s_min));
    let base = hang_pose(mug, rack, hook, side, s)?;
    let (at, d) = h.point_at(s);
    // Turn about the rod through the threading point.
    let turn = Rot::from_axis_angle(d, rng.random_range(-max_turn_deg..=max_turn_deg).to_radians());
    let about = compose(
        &compose(&pose(Rot::IDENTITY, at), &pose(turn, Vec3::ZERO)),
        &pose(Rot::IDENTITY, -at),
    );
    // Shift within the opening (perpendicular to the rod), at most half the free play.
    let play = (opening.clearance - h.section.bounding_radius()).max(0.0) * 0.5;
    let shift = Vec3::Z.reject_from_normalized(d).normalize() * rng.random_range(-play..=play);
    Some(compose(&pose(Rot::IDENTITY, shift), &compose(&about, &base)))
}

/// Run the demonstrations of one (mug, hook) pair.
pub fn demos_for_pair(
    mug: &Mug,
    rack: &Rack,
    hook: usize,
    params: &DemoParams,
    rng: &mut ChaCha8Rng,
) -> (Vec<Demo>, PairReport) {
    let mut demos = Vec::new();
    let mut report = PairReport {
        mug: mug.meta.id.clone(),
        rack: rack.meta.id.clone(),
        label: rack.hooks[hook].label.clone(),
        kept: 0,
        tried: 0,
        fell: 0,
        not_at_rest: 0,
        unthreaded: 0,
        overlapping: 0,
        side_flipped: 0,
        mean_settle_time: 0.0,
    };
    let max_tries = params.demos * params.max_tries_factor;
    while demos.len() < params.demos && report.tried < max_tries {
        report.tried += 1;
        let side = match params.variant {
            Variant::Ds1 => HangSide::Left,
            Variant::Ds2 => {
                if rng.random::<bool>() {
                    HangSide::Left
                } else {
                    HangSide::Right
                }
            }
        };
        let Some(start) = threaded_start(mug, rack, hook, side, params.max_turn_deg, rng) else {
            break;
        };
        let end = settle(mug, &start, rack, &Pose::IDENTITY, &params.sim);
        if end.fell {
            report.fell += 1;
            continue;
        }
        if !end.at_rest {
            report.not_at_rest += 1;
            continue;
        }
        let v = verdict(mug, &end.pose, rack, &Pose::IDENTITY);
        let (_, d) = rack.hooks[hook].point_at(0.5);
        if v.hook != Some(hook) {
            report.unthreaded += 1;
            continue;
        }
        if !v.success {
            report.overlapping += 1;
            continue;
        }
        if side_of(&end.pose, d) != side {
            report.side_flipped += 1;
            continue;
        }
        demos.push(Demo {
            mug: mug.meta.id.clone(),
            rack: rack.meta.id.clone(),
            hook,
            label: rack.hooks[hook].label.clone(),
            side,
            goal: pose_to_array(&end.pose),
            start: pose_to_array(&start),
            settle_time: end.time,
        });
    }
    report.kept = demos.len();
    if !demos.is_empty() {
        report.mean_settle_time = demos.iter().map(|d| d.settle_time).sum::<Real>() / demos.len() as Real;
    }
    (demos, report)
}
