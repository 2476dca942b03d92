//! Scene queries: the success test and the exact overlap that GDC runs per
//! candidate, and the load-time work per asset (voxelisation, sampling).

// The daemon's allocator: burn allocates per op, and timings must match the daemon's.
#[global_allocator]
static ALLOCATOR: lhgd_daemon::MiMalloc = lhgd_daemon::MiMalloc;

use criterion::{Criterion, criterion_group, criterion_main};
use lhgd_benches::assets;
use lhgd_engine::geometry::{Pose, Rot, Vec3, compose, pose};
use lhgd_engine::scene::success::verdict;
use lhgd_engine::scene::{HangSide, hang_pose};
use rand::SeedableRng;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let lib = assets();
    let mug = lib.mug("mug_train_000").unwrap();
    let rack = lib.rack("rack_curve").unwrap();
    let hung = hang_pose(mug, rack, 0, HangSide::Left, 0.6).unwrap();
    let clear = compose(&pose(Rot::IDENTITY, Vec3::new(0.0, 0.3, 0.0)), &hung);
    let into_post = hang_pose(mug, rack, 0, HangSide::Left, 0.05).unwrap();
    let id = Pose::IDENTITY;
    c.bench_function("penetration: hung (near, free)", |b| {
        b.iter(|| mug.solid.penetration(black_box(&hung), &rack.solid, &id))
    });
    c.bench_function("penetration: far apart (AABB only)", |b| {
        b.iter(|| mug.solid.penetration(black_box(&clear), &rack.solid, &id))
    });
    c.bench_function("penetration: body in the post", |b| {
        b.iter(|| mug.solid.penetration(black_box(&into_post), &rack.solid, &id))
    });
    c.bench_function("overlaps(0.5 mm): body in the post (early exit)", |b| {
        b.iter(|| {
            mug.solid
                .overlaps(black_box(&into_post), &rack.solid, &id, 0.0005)
        })
    });
    c.bench_function("success verdict (threading + overlap)", |b| {
        b.iter(|| verdict(mug, black_box(&hung), rack, &id))
    });
    c.bench_function("voxelize mug 2 mm", |b| {
        b.iter(|| mug.solid.voxelize(black_box(0.002)))
    });
    c.bench_function("voxelize rack 2 mm", |b| {
        b.iter(|| rack.solid.voxelize(black_box(0.002)))
    });
    c.bench_function("sample 1024 mug surface points", |b| {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        b.iter(|| mug.sample_cloud(black_box(1024), &mut rng))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
