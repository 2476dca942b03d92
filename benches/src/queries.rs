//! The benchmarks' query mixes, shared by the end-to-end and stage timers.

use lhgd_client::{GoalQuery, Instruction};
use lhgd_engine::geometry::{Vec3, pose_from_array};
use lhgd_engine::pipeline;
use lhgd_tests::clients::mug_query;

/// The user's setting: one camera view (1 mm noise, 1 % flying pixels) of a
/// held-out mug, no mug named, the pose given.
pub fn view_query(seed: u64, points: usize, k: usize) -> GoalQuery {
    use lhgd::dataset::samples::{CloudOptions, observe};
    let mut q = mug_query(seed, points, k);
    let mug = lhgd_tests::clients::assets()
        .mug("mug_unseen_000")
        .expect("shipped held-out mug");
    let mug_pose = pose_from_array(q.mug_pose.expect("mug_query gives the pose")).unwrap();
    let opts = CloudOptions {
        points,
        noise_std: 0.001,
        single_view: 1.0,
        outliers: 0.01,
    };
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed ^ 0x5eed);
    q.cloud = observe(mug, &mug_pose, &opts, &mut rng);
    q.known_mug = None;
    q
}

pub fn query(mix: &str, seed: u64, points: usize, k: usize) -> GoalQuery {
    match mix {
        "view" => view_query(seed, points, k),
        _ => mug_query(seed, points, k),
    }
}

/// The wire query as the engine's in-process query (GDC on, no deadline).
pub fn in_process(q: GoalQuery) -> pipeline::GoalQuery {
    let Instruction::Text(text) = q.instruction else {
        unreachable!("the mixes name hooks in words")
    };
    pipeline::GoalQuery {
        rack: q.rack,
        rack_pose: pose_from_array(q.rack_pose).expect("a mix's rack pose is valid"),
        mug_pose: q
            .mug_pose
            .map(|m| pose_from_array(m).expect("a mix's mug pose is valid")),
        known_mug: q.known_mug,
        instruction: pipeline::Instruction::Text(text),
        cloud: q.cloud.iter().map(|&c| Vec3::from_array(c)).collect(),
        k: q.k,
        seed: q.seed,
        skip_gdc: false,
        deadline: None,
    }
}
