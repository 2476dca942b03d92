//! Training samples derived from demonstrations (DESIGN §8): the scene as a
//! controller would see it — rack at a random place on the table, mug at a
//! random initial pose, the mug's surface cloud observed there — with the goal
//! pose and the instruction.

use lhgd_engine::geometry::{
    Real, Rot, Vec3, compose, pose, pose_from_array, pose_to_array, random_rotation,
};
use lhgd_engine::scene::Mug;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::dataset::demos::Demo;

/// How the observed cloud is made.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CloudOptions {
    pub points: usize,
    /// Standard deviation of Gaussian sensor noise per coordinate (m); 0 = none.
    pub noise_std: Real,
    /// Keep only the half of the mug facing a random camera direction.
    pub partial_view: bool,
}

impl Default for CloudOptions {
    fn default() -> Self {
        CloudOptions {
            points: 1024,
            noise_std: 0.0,
            partial_view: false,
        }
    }
}

/// One training sample; every pose is world frame `[x, y, z, qw, qx, qy, qz]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    pub mug: String,
    pub rack: String,
    pub hook: usize,
    pub label: String,
    pub instruction: String,
    pub rack_pose: [Real; 7],
    /// The mug's initial pose T_i (an input of the model, paper eq. 2).
    pub mug_pose: [Real; 7],
    /// The observed cloud at the initial pose.
    pub cloud: Vec<[Real; 3]>,
    pub goal: [Real; 7],
}

/// The instruction that names a hook (DESIGN §6).
pub fn instruction_for(label: &str) -> String {
    format!("place the mug on the {label} rack")
}

/// The mug's cloud observed at `mug_pose` (world), per `opts`.
pub fn observe<R: Rng + ?Sized>(
    mug: &Mug,
    mug_pose: &lhgd_engine::geometry::Pose,
    opts: &CloudOptions,
    rng: &mut R,
) -> Vec<[Real; 3]> {
    // Oversample when cropping, so the cloud keeps its size.
    let want = opts.points;
    let mut local = if opts.partial_view {
        let view = lhgd_engine::geometry::random_unit_vector(rng);
        let all = mug.sample_cloud(want * 3, rng);
        let centre = all.iter().copied().sum::<Vec3>() / all.len() as Real;
        let mut kept: Vec<Vec3> = all
            .into_iter()
            .filter(|p| (*p - centre).dot(view) >= 0.0)
            .collect();
        kept.truncate(want);
        kept
    } else {
        mug.sample_cloud(want, rng)
    };
    if opts.noise_std > 0.0 {
        let n = Normal::new(0.0, opts.noise_std).expect("finite positive std");
        for p in &mut local {
            *p += Vec3::new(n.sample(rng), n.sample(rng), n.sample(rng));
        }
    }
    local
        .iter()
        .map(|&p| mug_pose.transform_point(p).to_array())
        .collect()
}

/// Random rack and mug placement for one demo, and the cloud seen there.
pub fn sample_from_demo<R: Rng + ?Sized>(demo: &Demo, mug: &Mug, opts: &CloudOptions, rng: &mut R) -> Sample {
    // The rack somewhere on a 0.6 × 0.8 m table in front of the robot, any yaw.
    let yaw = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
    let rack_pose = pose(
        Rot::from_rotation_z(yaw),
        Vec3::new(rng.random_range(0.4..0.8), rng.random_range(-0.3..0.3), 0.0),
    );
    // The mug held somewhere beside it, in any orientation.
    let mug_pose = pose(
        random_rotation(rng),
        Vec3::new(
            rng.random_range(0.2..0.6),
            rng.random_range(-0.45..0.45),
            rng.random_range(0.05..0.35),
        ),
    );
    let goal_in_rack = pose_from_array(demo.goal).expect("demos hold unit quaternions");
    let goal = compose(&rack_pose, &goal_in_rack);
    Sample {
        mug: demo.mug.clone(),
        rack: demo.rack.clone(),
        hook: demo.hook,
        label: demo.label.clone(),
        instruction: instruction_for(&demo.label),
        rack_pose: pose_to_array(&rack_pose),
        mug_pose: pose_to_array(&mug_pose),
        cloud: observe(mug, &mug_pose, opts, rng),
        goal: pose_to_array(&goal),
    }
}
