//! `Pipeline::plan`, the one code path of daemon, benches and eval: answers in
//! the world frame, ranked, deterministic, with ΔT consistent with the goal, and
//! every user-caused error mapped to its wire status.

use burn::prelude::Device;
use lhgd_engine::gdc::GdcParams;
use lhgd_engine::geometry::{Pose, Vec3, inverse, pose, random_rotation, so3_exp};
use lhgd_engine::pipeline::{GoalQuery, Instruction, Pipeline, PipelineConfig};
use lhgd_shared::Status;
use lhgd_tests::committed_assets;
use rand::SeedableRng;

fn pipeline() -> Pipeline {
    let cfg = PipelineConfig {
        assets: committed_assets(),
        weights: committed_assets().join("weights/lhgd"),
        racks: vec![],
        rack_files: vec![],
        known_mugs: vec!["*".into()],
        steps: Some(25),
        gdc: GdcParams::default(),
        max_k: 64,
        max_points: 16384,
        inject_gdc_panic_seed: None,
    };
    Pipeline::load(cfg, &Device::flex()).expect("pipeline loads the shipped assets and weights")
}

fn query(p: &Pipeline, mug_id: &str, instruction: &str, known: bool, seed: u64) -> GoalQuery {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mug = p.assets.mug(mug_id).unwrap();
    let mug_pose = pose(random_rotation(&mut rng), Vec3::new(0.3, -0.2, 0.15));
    let cloud = mug
        .sample_cloud(1024, &mut rng)
        .into_iter()
        .map(|q| mug_pose.transform_point(q))
        .collect();
    GoalQuery {
        rack: "rack_height".into(),
        rack_pose: pose(so3_exp(Vec3::new(0.0, 0.0, 0.7)), Vec3::new(0.6, 0.1, 0.0)),
        mug_pose: Some(mug_pose),
        known_mug: known.then(|| mug_id.to_string()),
        instruction: Instruction::Text(instruction.into()),
        cloud,
        k: 8,
        seed,
        skip_gdc: false,
        deadline: None,
    }
}

#[test]
fn plans_are_ranked_world_frame_and_deterministic() {
    let p = pipeline();
    let qs = vec![
        query(&p, "mug_train_000", "place the mug on the higher rack", true, 1),
        query(&p, "mug_unseen_001", "Place the mug on the LOWER rack.", false, 2),
    ];
    let a = p.plan(&qs);
    let b = p.plan(&qs);
    for (i, (ra, rb)) in a.iter().zip(&b).enumerate() {
        let (ra, rb) = (ra.as_ref().unwrap(), rb.as_ref().unwrap());
        assert_eq!(ra.candidates, rb.candidates, "query {i}: same seed, same answer");
        assert_eq!(ra.candidates.len(), 8);
        for w in ra.candidates.windows(2) {
            assert!(!w[0].overlap || w[1].overlap, "free candidates come first");
            // An unknown mug's ranking puts those threaded through its
            // completed handle first (`gdc::rank`), then C_GDC.
            if w[0].overlap == w[1].overlap && qs[i].known_mug.is_some() {
                assert!(w[0].c_gdc >= w[1].c_gdc, "then by C_GDC");
            }
        }
        // ΔT moves each observed point to where the goal pose puts it.
        let q = &qs[i];
        let to_mug = inverse(&q.mug_pose.unwrap());
        for c in &ra.candidates {
            for x in q.cloud.iter().step_by(97) {
                let via_goal = c.goal.transform_point(to_mug.transform_point(*x));
                assert!(c.delta.transform_point(*x).distance(via_goal) < 1e-4);
            }
        }
        assert!(ra.timings.total_us >= ra.timings.diffusion_us);
    }
    // The named hook dominates: "higher" is hook 0, "lower" hook 1 of rack_height.
    let on =
        |r: &lhgd_engine::pipeline::GoalAnswer, h: usize| r.candidates.iter().filter(|c| c.hook == h).count();
    assert!(on(a[0].as_ref().unwrap(), 0) >= 5, "{:?}", a[0]);
    assert!(on(a[1].as_ref().unwrap(), 1) >= 5, "{:?}", a[1]);
    // The rack frame is respected: goals are near the rack's world position.
    for c in &a[0].as_ref().unwrap().candidates {
        assert!(
            c.goal.translation.distance(Vec3::new(0.6, 0.1, 0.25)) < 0.35,
            "{:?}",
            c.goal
        );
    }
}

#[test]
fn each_user_error_gets_its_status() {
    let p = pipeline();
    let good = query(&p, "mug_train_001", "place the mug on the higher rack", true, 3);
    let status = |q: GoalQuery| p.plan(&[q]).remove(0).unwrap_err().status();
    let mut q = good.clone();
    q.instruction = Instruction::Text("place the mug on the red rack".into());
    assert_eq!(status(q), Status::UngroundedInstruction);
    let mut q = good.clone();
    q.instruction = Instruction::Text("place the mug on the tilted rack".into());
    assert_eq!(status(q), Status::HookNotOnRack);
    let mut q = good.clone();
    q.rack = "rack_red".into();
    assert_eq!(status(q), Status::UnknownRack);
    let mut q = good.clone();
    q.cloud[3].z = f32::NAN;
    assert_eq!(status(q), Status::NonFinite);
    let mut q = good.clone();
    q.cloud.truncate(20);
    assert_eq!(status(q), Status::TooFewPoints);
    let mut q = good.clone();
    q.k = 0;
    assert_eq!(status(q), Status::BadParameter);
    let mut q = good.clone();
    q.known_mug = Some("mug_of_tea".into());
    assert_eq!(status(q), Status::UnknownMug);
    // Without a pose the frame is estimated; a cloud with no handle cannot be.
    let mut q = good.clone();
    q.mug_pose = None;
    assert!(
        p.plan(&[q.clone()]).remove(0).is_ok(),
        "pose estimated from the cloud"
    );
    q.cloud = (0..500)
        .map(|i| {
            Vec3::new(
                (i as f32 * 0.37).cos() * 0.04,
                (i as f32 * 0.37).sin() * 0.04,
                i as f32 * 1e-4,
            )
        })
        .collect();
    assert_eq!(status(q), Status::PoseNotEstimable);
    let mut q = good.clone();
    q.rack_pose = Pose {
        rotation: lhgd_engine::geometry::Rot::from_xyzw(0.0, 0.0, 0.0, 3.0),
        ..q.rack_pose
    };
    assert_eq!(status(q), Status::NotUnitQuaternion);
    let mut q = good.clone();
    q.instruction = Instruction::Embedding(vec![0.1; 384]);
    assert_eq!(status(q), Status::BadEmbedding);
    // A bad query does not spoil its batch mates.
    let mut bad = good.clone();
    bad.rack = "nope".into();
    let out = p.plan(&[bad, good.clone()]);
    assert!(out[0].is_err() && out[1].is_ok());
    // The table's own embedding is accepted like the sentence.
    let mut q = good;
    q.instruction = Instruction::Embedding(p.table.get("higher").unwrap().to_vec());
    assert!(p.plan(&[q]).remove(0).is_ok());
}

#[test]
fn gdc_leaves_no_overlapping_candidate_that_it_could_free() {
    let p = pipeline();
    let q = query(
        &p,
        "mug_train_002",
        "place the mug on the arbitrary rack",
        true,
        4,
    );
    let raw = p
        .plan(&[GoalQuery {
            skip_gdc: true,
            ..q.clone()
        }])
        .remove(0)
        .unwrap();
    let fixed = p.plan(&[q]).remove(0).unwrap();
    let free = |a: &lhgd_engine::pipeline::GoalAnswer| a.candidates.iter().filter(|c| !c.overlap).count();
    assert!(free(&fixed) >= free(&raw), "correction never adds overlaps");
    assert!(raw.candidates.iter().all(|c| c.iterations == 0));
}

#[test]
fn an_unknown_mug_is_planned_in_its_refitted_frame_and_answered_in_the_given_one() {
    let p = pipeline();
    let mut q = query(
        &p,
        "mug_unseen_002",
        "place the mug on the higher rack",
        false,
        11,
    );
    // The given frame 4 mm off the mug's axis, as a user's perception may be:
    // the completion refits the axis, and the network and GDC work about it.
    let given = q.mug_pose.unwrap();
    let off = pose(
        given.rotation,
        given.transform_point(Vec3::new(0.004, -0.003, 0.0)),
    );
    q.mug_pose = Some(off);
    let local: Vec<Vec3> = q.cloud.iter().map(|x| off.inverse_transform_point(*x)).collect();
    let completed = lhgd_engine::completion::CompletedMug::from_cloud(&local, 0.001).unwrap();
    assert_ne!(completed.to_local(), Pose::IDENTITY, "the axis is refitted");
    let a = p.plan(std::slice::from_ref(&q)).remove(0).unwrap();
    assert!(a.handle_seen, "a whole cloud shows the handle");
    // Goals are poses of the frame the query gave: ΔT ∘ given = goal.
    let to_mug = inverse(&off);
    for c in &a.candidates {
        for x in q.cloud.iter().step_by(97) {
            let via_goal = c.goal.transform_point(to_mug.transform_point(*x));
            assert!(c.delta.transform_point(*x).distance(via_goal) < 1e-4);
        }
    }
    // The same request planned twice: the same answer, bit for bit.
    assert_eq!(
        p.plan(std::slice::from_ref(&q)).remove(0).unwrap().candidates,
        a.candidates
    );
}

#[test]
fn a_cloud_that_hides_the_handle_is_answered_with_handle_not_seen() {
    let p = pipeline();
    let mug = p.assets.mug("mug_unseen_003").unwrap();
    let mut q = query(
        &p,
        "mug_unseen_003",
        "place the mug on the higher rack",
        false,
        12,
    );
    // Keep the body's points only (mug frame: the handle stands out toward +x).
    let mug_pose = q.mug_pose.unwrap();
    let to_mug = inverse(&mug_pose);
    let params = mug.meta.params.as_ref().expect("a generated mug");
    let wall = params.radius.max(params.top_radius());
    q.cloud.retain(|x| {
        let m = to_mug.transform_point(*x);
        m.x.hypot(m.y) < wall + 0.001
    });
    assert!(q.cloud.len() > 500, "{} body points", q.cloud.len());
    let a = p.plan(std::slice::from_ref(&q)).remove(0).unwrap();
    assert!(!a.handle_seen, "no point of the handle was sent");
    // A known mug's mesh always shows its handle.
    q.known_mug = Some("mug_unseen_003".into());
    assert!(p.plan(&[q]).remove(0).unwrap().handle_seen);
}
