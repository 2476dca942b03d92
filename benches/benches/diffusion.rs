//! The model-free diffusion maths: IGSO(3) sampling and one reverse step of the
//! hybrid scheduler for 1 / 32 / 1024 poses (network excluded: the model output
//! is a fixed tensor, so this is exactly the scheduler's own cost per step).

// The daemon's allocator: burn allocates per op, and timings must match the daemon's.
#[global_allocator]
static ALLOCATOR: lhgd_daemon::MiMalloc = lhgd_daemon::MiMalloc;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use lhgd_engine::geometry::Vec3;
use lhgd_engine::igso3::Igso3;
use lhgd_engine::schedule::{HybridScheduler, SchedulerConfig};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("igso3 sample");
    for eps2 in [1e-4, 0.1, 1.0] {
        let table = Igso3::new(eps2).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        g.throughput(Throughput::Elements(1));
        g.bench_with_input(BenchmarkId::new("rotation", eps2), &eps2, |b, _| {
            b.iter(|| table.sample(&mut rng))
        });
    }
    g.bench_function("table build (eps2=0.1)", |b| {
        b.iter(|| Igso3::new(black_box(0.1)).unwrap())
    });
    g.finish();

    let s = HybridScheduler::new(SchedulerConfig::default_for(50)).unwrap();
    let mut g = c.benchmark_group("reverse step (no network)");
    for n in [1usize, 32, 1024] {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let poses: Vec<_> = (0..n).map(|_| s.sample_prior(&mut rng).unwrap()).collect();
        let outs = vec![[Vec3::new(0.1, -0.2, 0.3), Vec3::new(0.05, 0.0, -0.1)]; n];
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| s.step_batch(black_box(&outs), 10, &poses, &mut rng).unwrap())
        });
    }
    g.finish();
    c.bench_function("scheduler build (T=50, all tables)", |b| {
        b.iter(|| HybridScheduler::new(SchedulerConfig::default_for(black_box(50))).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
