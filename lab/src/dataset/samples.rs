//! Training samples derived from demonstrations (DESIGN §8): the scene as a
//! controller would see it — rack at a random place on the table, mug at a
//! random initial pose, the mug's surface cloud observed there — with the goal
//! pose and the instruction.

use lhgd_engine::geometry::{
    Pose, Real, Rot, Vec3, compose, pose, pose_from_array, pose_to_array, random_rotation,
};
use lhgd_engine::scene::Mug;
use lhgd_engine::scene::sensor::{SensorNoise, degrade, random_eye};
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
    /// Probability that a cloud is one depth camera's view (ray cast against
    /// the mesh, so self-occluded) instead of the whole surface: 0 = always
    /// the whole surface, 1 = always a single view, between = a mix.
    pub single_view: Real,
    /// Fraction of a single view's points that are flying pixels, moved along
    /// their ray by up to ±[`OUTLIER_RANGE`].
    pub outliers: Real,
}

impl Default for CloudOptions {
    fn default() -> Self {
        CloudOptions {
            points: 1024,
            noise_std: 0.0,
            single_view: 0.0,
            outliers: 0.0,
        }
    }
}

/// Distance of the depth camera from the mug's centre (m): a wrist or head
/// camera looking at a mug held in front of the robot.
pub const CAMERA_DISTANCE: (Real, Real) = (0.4, 1.0);
/// How far a flying pixel moves along its ray (m).
pub const OUTLIER_RANGE: Real = 0.03;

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

/// The mug's cloud observed at `mug_pose` (world), per `opts`: the one sensor
/// model of the project, used by the dataset, training and evaluation alike.
///
/// A single view comes from a camera at a random direction about the mug
/// ([`CAMERA_DISTANCE`] away), ray cast against the mug's mesh
/// ([`lhgd_engine::scene::sensor`]); a full cloud is area-sampled from the
/// whole surface, as a fused multi-view scan would be.
pub fn observe<R: Rng + ?Sized>(
    mug: &Mug,
    mug_pose: &lhgd_engine::geometry::Pose,
    opts: &CloudOptions,
    rng: &mut R,
) -> Vec<[Real; 3]> {
    let single = opts.single_view > 0.0 && rng.random_bool(opts.single_view.clamp(0.0, 1.0) as f64);
    let local: Vec<Vec3> = if single {
        let eye = random_eye(mug.rays.centre(), CAMERA_DISTANCE, rng);
        // Cannot fail: every loaded mug has a non-empty mesh (checked at load),
        // the camera is far outside it, and the ray through the image centre
        // meets a mug from any side (its wall, or its bottom through the opening).
        let mut view = mug
            .rays
            .view(eye, opts.points, rng)
            .expect("a camera 0.4 m or more away sees a loaded mug");
        let noise = SensorNoise {
            std: opts.noise_std,
            outlier_fraction: opts.outliers,
            outlier_range: OUTLIER_RANGE,
        };
        degrade(&mut view, &noise, rng);
        view.into_iter().map(|(p, _)| p).collect()
    } else {
        let mut cloud = mug.sample_cloud(opts.points, rng);
        if opts.noise_std > 0.0 {
            let n = Normal::new(0.0, opts.noise_std).expect("finite positive std");
            for p in &mut cloud {
                *p += Vec3::new(n.sample(rng), n.sample(rng), n.sample(rng));
            }
        }
        cloud
    };
    local
        .iter()
        .map(|&p| mug_pose.transform_point(p).to_array())
        .collect()
}

/// Where a random scene puts the rack and the mug (world frame, metres and
/// radians; each a half-open range `(lo, hi)`, or a fixed value when `lo == hi`,
/// which draws nothing). The commands differ in these numbers only; the
/// drawing, its order of random draws and the sensor model are one code path
/// ([`RandomScene::draw`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Yaw of the rack about world z.
    pub rack_yaw: (Real, Real),
    pub rack_x: (Real, Real),
    pub rack_y: (Real, Real),
    /// The mug's position; its orientation is always uniform on SO(3).
    pub mug_x: (Real, Real),
    pub mug_y: (Real, Real),
    pub mug_z: (Real, Real),
}

impl Placement {
    /// Training: the rack anywhere on a 0.6 × 0.8 m table in front of the
    /// robot at any yaw; the mug held somewhere beside it.
    pub const TRAINING: Placement = Placement {
        rack_yaw: (-std::f32::consts::PI, std::f32::consts::PI),
        rack_x: (0.4, 0.8),
        rack_y: (-0.3, 0.3),
        mug_x: (0.2, 0.6),
        mug_y: (-0.45, 0.45),
        mug_z: (0.05, 0.35),
    };
}

/// A rack pose, a true mug pose and the cloud the sensor sees there.
#[derive(Debug, Clone, PartialEq)]
pub struct RandomScene {
    pub rack_pose: Pose,
    pub mug_pose: Pose,
    /// World frame, as [`observe`] makes it.
    pub cloud: Vec<Vec3>,
}

/// A value of `range`: fixed when its ends agree, else uniform in it.
fn draw<R: Rng + ?Sized>(range: (Real, Real), rng: &mut R) -> Real {
    if range.0 == range.1 {
        range.0
    } else {
        rng.random_range(range.0..range.1)
    }
}

impl RandomScene {
    /// The one scene builder of the dataset, the evaluation, `lhgd demo` and
    /// `lhgd plan`: rack pose, then mug orientation and position, then the
    /// observed cloud, all from `rng` in that order.
    pub fn draw<R: Rng + ?Sized>(
        mug: &Mug,
        at: &Placement,
        cloud: &CloudOptions,
        rng: &mut R,
    ) -> RandomScene {
        let yaw = draw(at.rack_yaw, rng);
        let (rx, ry) = (draw(at.rack_x, rng), draw(at.rack_y, rng));
        let rack_pose = pose(Rot::from_rotation_z(yaw), Vec3::new(rx, ry, 0.0));
        let rotation = random_rotation(rng);
        let (mx, my, mz) = (draw(at.mug_x, rng), draw(at.mug_y, rng), draw(at.mug_z, rng));
        let mug_pose = pose(rotation, Vec3::new(mx, my, mz));
        let cloud = observe(mug, &mug_pose, cloud, rng)
            .into_iter()
            .map(Vec3::from_array)
            .collect();
        RandomScene {
            rack_pose,
            mug_pose,
            cloud,
        }
    }
}

/// Random rack and mug placement for one demo, and the cloud seen there.
pub fn sample_from_demo<R: Rng + ?Sized>(demo: &Demo, mug: &Mug, opts: &CloudOptions, rng: &mut R) -> Sample {
    let scene = RandomScene::draw(mug, &Placement::TRAINING, opts, rng);
    let goal_in_rack = pose_from_array(demo.goal).expect("demos hold unit quaternions");
    let goal = compose(&scene.rack_pose, &goal_in_rack);
    Sample {
        mug: demo.mug.clone(),
        rack: demo.rack.clone(),
        hook: demo.hook,
        label: demo.label.clone(),
        instruction: instruction_for(&demo.label),
        rack_pose: pose_to_array(&scene.rack_pose),
        mug_pose: pose_to_array(&scene.mug_pose),
        cloud: scene.cloud.iter().map(|p| p.to_array()).collect(),
        goal: pose_to_array(&goal),
    }
}
