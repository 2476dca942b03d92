//! SO(3) maps of `engine::geometry`: the per-candidate maths of every diffusion step.

// The daemon's allocator: burn allocates per op, and timings must match the daemon's.
#[global_allocator]
static ALLOCATOR: lhgd_daemon::MiMalloc = lhgd_daemon::MiMalloc;

use criterion::{Criterion, criterion_group, criterion_main};
use lhgd_engine::geometry::{Vec3, geodesic_deg, lambda, random_rotation, so3_exp, so3_log};
use rand::SeedableRng;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let rots: Vec<_> = (0..1024).map(|_| random_rotation(&mut rng)).collect();
    let vecs: Vec<Vec3> = rots.iter().map(|&r| so3_log(r)).collect();
    c.bench_function("so3_exp x1024", |b| {
        b.iter(|| {
            vecs.iter()
                .map(|&v| so3_exp(black_box(v)))
                .fold(0.0, |a, q| a + q.w)
        })
    });
    c.bench_function("so3_log x1024", |b| {
        b.iter(|| {
            rots.iter()
                .map(|&r| so3_log(black_box(r)))
                .fold(0.0, |a, v| a + v.x)
        })
    });
    c.bench_function("lambda x1024", |b| {
        b.iter(|| {
            rots.iter()
                .map(|&r| lambda(black_box(0.7), r))
                .fold(0.0, |a, q| a + q.w)
        })
    });
    c.bench_function("geodesic_deg x1024", |b| {
        b.iter(|| {
            rots.windows(2)
                .map(|w| geodesic_deg(black_box(w[0]), w[1]))
                .sum::<f32>()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
