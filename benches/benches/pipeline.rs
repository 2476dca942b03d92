//! The in-process pipeline (the latency floor of the daemon) with the shipped
//! weights: one query of K = 32 end to end, its stages, and GDC per candidate.

// The daemon's allocator: burn allocates per op, and timings must match the daemon's.
#[global_allocator]
static ALLOCATOR: lhgd_daemon::MiMalloc = lhgd_daemon::MiMalloc;

use burn::prelude::Device;
use criterion::{Criterion, criterion_group, criterion_main};
use lhgd_engine::gdc::{GdcParams, MugModel, correct_and_rank};
use lhgd_engine::geometry::{Rot, Vec3, compose, pose, random_rotation};
use lhgd_engine::pipeline::{GoalQuery, Instruction, Pipeline, PipelineConfig};
use lhgd_engine::scene::{HangSide, hang_pose};
use rand::SeedableRng;
use std::hint::black_box;
use std::path::PathBuf;

fn bench(c: &mut Criterion) {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../assets");
    let cfg = PipelineConfig::defaults(root.clone(), root.join("weights/lhgd"));
    let p = Pipeline::load(cfg, &Device::flex()).expect("shipped weights");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mug = p.assets.mug("mug_unseen_000").unwrap();
    let mug_pose = pose(random_rotation(&mut rng), Vec3::new(0.3, -0.2, 0.2));
    let cloud: Vec<Vec3> = mug
        .sample_cloud(1024, &mut rng)
        .into_iter()
        .map(|q| mug_pose.transform_point(q))
        .collect();
    let query = |k: usize, skip_gdc: bool| GoalQuery {
        rack: "rack_height".into(),
        rack_pose: pose(Rot::from_rotation_z(0.4), Vec3::new(0.6, 0.0, 0.0)),
        mug_pose: Some(mug_pose),
        known_mug: Some("mug_unseen_000".into()),
        instruction: Instruction::Text("place the mug on the higher rack".into()),
        cloud: cloud.clone(),
        k,
        seed: 3,
        skip_gdc,
        deadline: None,
    };
    let mut g = c.benchmark_group("pipeline.plan, 1 query, 1024 points, T=50");
    g.sample_size(10);
    for k in [1usize, 8, 32] {
        g.bench_function(format!("K={k}, GDC on"), |b| {
            b.iter(|| p.plan(black_box(&[query(k, false)])))
        });
    }
    g.bench_function("K=32, GDC off (scores only)", |b| {
        b.iter(|| p.plan(black_box(&[query(32, true)])))
    });
    g.finish();

    let rack = p.assets.rack("rack_height").unwrap();
    let model = MugModel::known(mug);
    let hung = hang_pose(mug, rack, 0, HangSide::Left, 0.6).unwrap();
    let free: Vec<_> = (0..32).map(|_| hung).collect();
    let sunk: Vec<_> = (0..32)
        .map(|_| compose(&pose(Rot::IDENTITY, Vec3::new(0.0, 0.0, -0.012)), &hung))
        .collect();
    let params = GdcParams::default();
    // The same mug unknown: completed from one camera view of it.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let eye = lhgd_engine::scene::sensor::random_eye(mug.rays.centre(), (0.4, 1.0), &mut rng);
    let view = mug.rays.view_points(eye, 1024, &mut rng).unwrap();
    let completed = MugModel::completed(&view, 0.0).unwrap();
    // The same view at a 16 384-point camera (#15 asks for both sizes).
    let dense = mug.rays.view_points(eye, 16_384, &mut rng).unwrap();
    let completed_dense = MugModel::completed(&dense, 0.0).unwrap();
    for (name, model) in [
        ("known mesh", &model),
        ("unknown, completed from one view", &completed),
        ("unknown, completed from one 16 384-point view", &completed_dense),
    ] {
        let mut g = c.benchmark_group(format!("gdc, {name}"));
        g.bench_function("1 free candidate (overlap test + C_GDC)", |b| {
            b.iter(|| {
                correct_and_rank(model, black_box(&free[..1]), rack, -Vec3::Z, &params, 1, None).unwrap()
            })
        });
        g.bench_function("32 free candidates (overlap test + C_GDC)", |b| {
            b.iter(|| correct_and_rank(model, black_box(&free), rack, -Vec3::Z, &params, 1, None).unwrap())
        });
        g.sample_size(10);
        g.bench_function("32 overlapping candidates (correction loop)", |b| {
            b.iter(|| correct_and_rank(model, black_box(&sunk), rack, -Vec3::Z, &params, 1, None).unwrap())
        });
        g.finish();
    }
    g_completion(c, &view);
}

/// Building the completed model itself (once per unknown-mug request).
fn g_completion(c: &mut Criterion, view: &[Vec3]) {
    c.bench_function(
        "completion: CompletedMug + C_GDC samples from a 1024-point view",
        |b| b.iter(|| MugModel::completed(black_box(view), 0.0).unwrap()),
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
