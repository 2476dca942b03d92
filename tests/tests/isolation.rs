//! Isolation by construction (issue #17): a request's answer depends on that
//! request alone. An in-process caller can hand `Pipeline::plan` anything —
//! NaN, 1e38, subnormals, unnormalised quaternions, absurd K, past deadlines,
//! a seed that panics its GDC — bypassing the wire's checks; whatever a
//! query R holds, a valid batch mate V gets bit for bit the answer V gets
//! planned alone.
//!
//! The differential fuzz runs 1000 cases (`LHGD_ISOLATION_CASES` for more);
//! each case derives from one printed seed, so a failure replays with
//! `LHGD_ISOLATION_SEED=<seed> LHGD_ISOLATION_CASES=1`.

use std::sync::OnceLock;
use std::time::{Duration, Instant};

use burn::prelude::Device;
use lhgd_engine::geometry::{Pose, Rot, Vec3, pose, pose_to_array, random_rotation};
use lhgd_engine::pipeline::{GoalAnswer, GoalQuery, Instruction, Pipeline, PipelineConfig, PlanError};
use lhgd_shared::Status;
use lhgd_tests::committed_assets;
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Seed whose GDC panics (the pipeline's test hook).
const PANIC_SEED: u64 = 0xdead;

fn pipeline() -> &'static Pipeline {
    static P: OnceLock<Pipeline> = OnceLock::new();
    P.get_or_init(|| {
        let mut cfg = PipelineConfig::defaults(committed_assets(), committed_assets().join("weights/lhgd"));
        cfg.racks = vec!["rack_height".into(), "rack_curve".into()];
        cfg.steps = Some(3);
        cfg.gdc.max_iters = 4;
        cfg.max_k = 8;
        cfg.max_points = 2048;
        cfg.inject_gdc_panic_seed = Some(PANIC_SEED);
        Pipeline::load(cfg, &Device::flex()).expect("the shipped pipeline loads")
    })
}

/// A shipped mug's surface at a pose, in the world frame.
fn mug_cloud(id: &str, at: &Pose, n: usize, seed: u64) -> Vec<Vec3> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    pipeline()
        .assets
        .mug(id)
        .unwrap()
        .sample_cloud(n, &mut rng)
        .into_iter()
        .map(|p| at.transform_point(p))
        .collect()
}

/// The fixed valid request V: an unknown mug (its cloud is the GDC model).
fn valid_query() -> GoalQuery {
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let at = pose(random_rotation(&mut rng), Vec3::new(0.3, -0.2, 0.1));
    GoalQuery {
        rack: "rack_height".into(),
        rack_pose: pose(Rot::from_rotation_z(0.3), Vec3::new(0.6, 0.1, 0.0)),
        mug_pose: Some(at),
        known_mug: None,
        instruction: Instruction::Text("place the mug on the higher rack".into()),
        cloud: mug_cloud("mug_unseen_002", &at, 300, 5),
        k: 3,
        seed: 7,
        skip_gdc: false,
        deadline: None,
    }
}

/// Everything of an answer that a client acts on, as bits.
fn bits(a: &Result<GoalAnswer, PlanError>) -> Bits {
    match a {
        Ok(a) => Ok((
            a.candidates
                .iter()
                .map(|c| {
                    let g = pose_to_array(&c.goal);
                    let d = pose_to_array(&c.delta);
                    let mut out = [0u32; 16];
                    for i in 0..7 {
                        out[i] = g[i].to_bits();
                        out[7 + i] = d[i].to_bits();
                    }
                    out[14] = c.c_gdc.to_bits();
                    out[15] = (c.iterations as u32) << 9 | (c.overlap as u32) << 8 | c.hook as u32;
                    out
                })
                .collect(),
            a.hook.clone(),
        )),
        Err(e) => Err(e.status()),
    }
}

/// An answer as bits (one row per candidate) and its grounded hook, or its status.
type Bits = Result<(Vec<[u32; 16]>, Option<String>), Status>;

fn alone() -> &'static Bits {
    static A: OnceLock<Bits> = OnceLock::new();
    A.get_or_init(|| {
        let a = bits(&pipeline().plan(&[valid_query()]).remove(0));
        assert!(a.is_ok(), "V itself must plan: {a:?}");
        a
    })
}

/// A number an adversarial caller might send.
fn wild(rng: &mut ChaCha8Rng, sane: f32) -> f32 {
    match rng.random_range(0..12) {
        0 => f32::from_bits(rng.next_u32()), // any bit pattern: NaN, ∞, subnormal, 1e38
        1 => [1e20, -1e20, 3.4e38, -3.4e38, 1e-40, f32::MIN_POSITIVE][rng.random_range(0..6)],
        2 => [f32::NAN, f32::INFINITY, f32::NEG_INFINITY][rng.random_range(0..3)],
        3 => rng.random_range(-150.0..150.0),
        4 => sane * rng.random_range(0.5..2.0),
        _ => sane,
    }
}

/// An arbitrary query R, from plausible to absurd: half the cases are
/// hostile (each field corrupted with probability 0.15), the other half stay
/// inside every bound but are odd (degenerate clouds, subnormals, a cloud at
/// the 1 m extent, any K, seed, instruction or deadline), so that the fuzz
/// reaches the diffusion and GDC stages, not only validation.
fn arbitrary_query(rng: &mut ChaCha8Rng) -> GoalQuery {
    let p = if rng.random_bool(0.5) { 0.15 } else { 0.0 };
    let mut q = valid_query();
    let mug = ["mug_train_000", "mug_unseen_001", "mug_train_004"][rng.random_range(0..3)];
    let at = pose(random_rotation(rng), Vec3::new(0.25, 0.1, 0.05));
    let n = if rng.random_bool(p) {
        [0, 10, 63][rng.random_range(0..3)]
    } else {
        rng.random_range(64..900)
    };
    q.cloud = mug_cloud(mug, &at, n.max(1), rng.next_u64());
    q.cloud.truncate(n);
    match rng.random_range(0..10) {
        // Degenerate but in bounds: one point repeated, a segment, subnormal jitter.
        0 => q.cloud.iter_mut().for_each(|x| *x = at.translation),
        1 => {
            let len = q.cloud.len().max(1) as f32;
            q.cloud
                .iter_mut()
                .enumerate()
                .for_each(|(i, x)| *x = at.translation + Vec3::X * (0.99 * i as f32 / len - 0.495))
        }
        2 => q.cloud.iter_mut().for_each(|x| x.z += 1e-40),
        _ => {}
    }
    if rng.random_bool(p) {
        for x in q.cloud.iter_mut() {
            if rng.random_bool(0.05) {
                *x = Vec3::new(wild(rng, x.x), wild(rng, x.y), wild(rng, x.z));
            }
        }
    }
    if rng.random_bool(p) {
        // Scale the whole cloud: millimetres sent as metres, and worse.
        let s = [1e3, 1e6, 1e-3, 37.0][rng.random_range(0..4)];
        q.cloud.iter_mut().for_each(|x| *x *= s);
    }
    let wild_pose = |rng: &mut ChaCha8Rng, pose_in: Pose| -> Pose {
        if !rng.random_bool(p) {
            return pose_in;
        }
        let t = pose_in.translation;
        let r = pose_in.rotation;
        pose(
            Rot::from_xyzw(wild(rng, r.x), wild(rng, r.y), wild(rng, r.z), wild(rng, r.w)),
            Vec3::new(wild(rng, t.x), wild(rng, t.y), wild(rng, t.z)),
        )
    };
    q.mug_pose = if rng.random_bool(0.2) {
        None
    } else {
        // In bounds: the stated pose up to 0.9 m off the cloud.
        let off = if rng.random_bool(0.2) {
            Vec3::Y * rng.random_range(0.0..0.9)
        } else {
            Vec3::ZERO
        };
        Some(wild_pose(rng, pose(at.rotation, at.translation + off)))
    };
    q.rack_pose = if rng.random_bool(0.3) {
        pose(
            random_rotation(rng),
            Vec3::new(rng.random_range(-90.0..90.0), 0.0, 0.0),
        )
    } else {
        q.rack_pose
    };
    q.rack_pose = wild_pose(rng, q.rack_pose);
    q.rack = if rng.random_bool(p) {
        "rack_nope"
    } else {
        ["rack_height", "rack_curve"][rng.random_range(0..2)]
    }
    .into();
    q.known_mug = match rng.random_range(0..4) {
        0 => Some("mug_train_000".into()),
        1 => Some(mug.into()),
        2 if rng.random_bool(p) => Some("mug_nope".into()),
        _ => None,
    };
    q.instruction = match rng.random_range(0..8) {
        0 => Instruction::Text("place the mug on the lower rack".into()),
        1 => Instruction::Text("hang it on the curved hook".into()),
        2 => Instruction::Text("any".into()),
        3 if rng.random_bool(p) => Instruction::Text("place the mug on the red rack".into()),
        4 if rng.random_bool(p) => Instruction::Text("x".repeat(rng.random_range(0..400))),
        5 if rng.random_bool(p) => Instruction::Embedding((0..384).map(|_| wild(rng, 0.05)).collect()),
        6 => Instruction::Embedding(pipeline().table.get("higher").unwrap().to_vec()),
        _ => Instruction::Text("place the mug on the higher rack".into()),
    };
    q.k = if rng.random_bool(p) {
        [0, 9, 10_000][rng.random_range(0..3)]
    } else {
        rng.random_range(1..=8)
    };
    q.seed = if rng.random_bool(0.1) {
        PANIC_SEED
    } else {
        rng.next_u64()
    };
    q.skip_gdc = rng.random_bool(0.2);
    q.deadline = match rng.random_range(0..10) {
        0 => Some(Instant::now()),
        1 => Some(Instant::now() + Duration::from_micros(rng.random_range(0..3000))),
        _ => None,
    };
    q
}

#[test]
fn batch_mates_never_change_an_answer() {
    let cases: u64 = std::env::var("LHGD_ISOLATION_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1000);
    let base: u64 = std::env::var("LHGD_ISOLATION_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0x150_1a7e);
    let v = valid_query();
    let want = alone();
    let mut statuses = std::collections::BTreeMap::<&str, usize>::new();
    for case in 0..cases {
        let seed = base + case;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let r = arbitrary_query(&mut rng);
        // V after R, or before it: its rows sit at either end of the batch.
        let v_first = rng.random_bool(0.5);
        let batch = if v_first {
            vec![v.clone(), r.clone()]
        } else {
            vec![r.clone(), v.clone()]
        };
        let out = pipeline().plan(&batch);
        let (got_v, got_r) = if v_first {
            (&out[0], &out[1])
        } else {
            (&out[1], &out[0])
        };
        *statuses
            .entry(got_r.as_ref().map_or_else(|e| e.status().name(), |_| "Ok"))
            .or_default() += 1;
        assert_eq!(
            &bits(got_v),
            want,
            "case seed {seed} (replay: LHGD_ISOLATION_SEED={seed} LHGD_ISOLATION_CASES=1): V changed next to R = {r:?} → {got_r:?}"
        );
        if let Err(e) = got_r {
            assert!(!e.to_string().is_empty(), "case seed {seed}: empty message");
        }
    }
    eprintln!("{cases} cases from seed {base}: R answered {statuses:?}; V identical in all");
    // The fuzz must reach the deep stages, not stop at validation.
    assert!(statuses.get("Ok").copied().unwrap_or(0) > 0, "{statuses:?}");
}

#[test]
fn a_panic_in_one_querys_gdc_answers_that_query_internal_and_no_other() {
    let v = valid_query();
    let bad = GoalQuery {
        seed: PANIC_SEED,
        ..valid_query()
    };
    let out = pipeline().plan(&[bad, v.clone(), v]);
    assert_eq!(out[0].as_ref().unwrap_err().status(), Status::Internal);
    assert!(
        out[0].as_ref().unwrap_err().to_string().contains("panic"),
        "{:?}",
        out[0]
    );
    assert_eq!(&bits(&out[1]), alone());
    assert_eq!(&bits(&out[2]), alone());
}

#[test]
fn a_query_past_its_deadline_stops_at_the_next_stage_and_spares_its_batch_mates() {
    let late = GoalQuery {
        deadline: Some(Instant::now()),
        ..valid_query()
    };
    let out = pipeline().plan(&[late, valid_query()]);
    let e = out[0].as_ref().unwrap_err();
    assert_eq!(e.status(), Status::DeadlineExceeded);
    assert!(e.to_string().contains("before the diffusion"), "{e}");
    assert_eq!(&bits(&out[1]), alone());
}

#[test]
fn finite_extremes_are_out_of_workspace_even_in_process() {
    let mut far = valid_query();
    far.cloud[10].x = 1e20;
    let mut huge_pose = valid_query();
    huge_pose.mug_pose.as_mut().unwrap().translation.y = -3e38;
    let mut wide = valid_query();
    wide.cloud[0].z += 5.0;
    let mut millimetres = valid_query();
    millimetres.mug_pose = None;
    millimetres.cloud.iter_mut().for_each(|p| *p *= 1000.0);
    let out = pipeline().plan(&[far, huge_pose, wide, millimetres, valid_query()]);
    for (i, r) in out[..4].iter().enumerate() {
        assert_eq!(
            r.as_ref().unwrap_err().status(),
            Status::OutOfWorkspace,
            "query {i}: {r:?}"
        );
    }
    assert_eq!(&bits(&out[4]), alone());
}
